"""ease: self-supervised event perception in video (EASE)."""

__version__ = "0.1.0"
