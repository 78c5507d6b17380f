"""matplotlib figures (imported lazily; the core never imports matplotlib)."""
