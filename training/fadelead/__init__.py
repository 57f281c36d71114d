"""FadeLead training for FadeLink: data, model, losses, training and evaluation (training/README.md)."""
