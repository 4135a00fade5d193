"""Data: fetch (hub or synthetic), manifests, episode split, windows, statistics, frame cache."""
