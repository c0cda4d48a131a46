"""Walking primitives at run time: the reference-sample type, the primitive protocol, library
entries evaluated with NumPy, and learned generators' predictions (no casadi, sklearn or torch)."""
