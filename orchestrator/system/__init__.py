"""The system model: what is co-simulated, read from every source (system/model.py)."""
