"""Spec-inference networks (PyTorch): models, training, inference."""
