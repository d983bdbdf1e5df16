"""The paper's experiments on the simulator: Table I (``pbig``) and Table II (``plan``)."""
