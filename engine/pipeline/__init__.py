"""What the commands and ``engine.batch`` share, between the scene and them.

* :mod:`~engine.pipeline.files`: build a scene from files (what a file is, by its
  extension; the scene options' checks);
* :mod:`~engine.pipeline.bake`: the posed meshes of a frame range, as arrays;
* :mod:`~engine.pipeline.summary`: what a file holds (``info``);
* :mod:`~engine.pipeline.compare`: the GPU and CPU paths side by side (``check``);
* :mod:`~engine.pipeline.render`: a frame or a clip, headless.

A command parses its arguments, calls these and prints; a batch worker calls the
same functions on each input.
"""

from engine.pipeline.files import kind_of, scene_from_files

__all__ = ["kind_of", "scene_from_files"]
