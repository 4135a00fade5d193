"""The grafting interface: encoder registry, the fixed pool+LayerNorm+Linear interface, protocols."""
