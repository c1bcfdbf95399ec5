"""Shared fixtures. Test data are generated from seeded RNGs (np.random.RandomState)."""
