"""Online gait: primitive blending, the pattern generator and the walking controller."""
