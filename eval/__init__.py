"""Evaluation: named scenarios, the scoring harness, the paper's reproduction and ``ahc-eval``."""
