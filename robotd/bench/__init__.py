"""The performance budget: one section per subsystem, measured side by side (``robotd bench``)."""
