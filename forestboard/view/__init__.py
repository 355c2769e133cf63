"""Views of a mission: Foxglove export, playback and live, pictures, the scenario map, and the shared
palette."""
