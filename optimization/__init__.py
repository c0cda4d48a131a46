"""Offline optimization: cyclic walking primitives of the SEA biped (paper sec. IV)."""
