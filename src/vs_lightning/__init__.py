"""vs_lightning: learned end-to-end visual servoing (Saxena et al., ICRA 2017) with PyTorch Lightning."""

__version__ = "0.1.0"
