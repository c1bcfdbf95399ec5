"""Saliency backends: callables that map a BGR frame to a map in [0, 1]."""
