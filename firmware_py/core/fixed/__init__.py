"""Fixed-point (integer-only) variant of the model-based detector: Q formats in qspec, the step in model_fdi_q."""
