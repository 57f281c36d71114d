"""FadeLead training for FadeLink: data, model, losses, training, evaluation (README.md)."""
