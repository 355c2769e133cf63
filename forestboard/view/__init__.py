"""Views of a mission: Foxglove export, playback and live, pictures, and the shared palette."""
