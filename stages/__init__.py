"""One module per pipeline stage; each exposes `run(ctx: StageContext)` and is named in pipeline.yaml."""
