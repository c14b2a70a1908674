"""Readers and writers for the standard on-disk layouts of each field."""
