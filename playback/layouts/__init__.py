"""The Foxglove layout that ships with the toolkit (see playback.foxglove_layout)."""
