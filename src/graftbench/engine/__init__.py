"""The pipeline engine: a DAG of stages declared in pipeline.yaml, cached by the hash of their inputs.

The engine knows nothing about robots or encoders. It reads three files --
``pipeline.yaml`` (what the stages are), a profile (every parameter), ``freeze.yaml`` (the
pre-registration) -- expands matrix stages into cells, computes one cache key per node, runs what
is stale and publishes each result as a stamped, content-verified artifact in the store.
"""
