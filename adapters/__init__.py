"""Adapters: the command line, files, drawing; they use the engine, never the reverse."""
