"""Result files, events and atomic writes. Imports no plant and no controller."""
