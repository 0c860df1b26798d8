"""Animation: skeleton posing, binding, playback clock."""
