"""The scene renderer: compute skinning + raster pass, into any framebuffer.

Usage (headless)::

    ctx = engine.gpu.context.create_headless()
    renderer = SceneRenderer(ctx, scene, (960, 540))
    renderer.camera.frame_bounds(*scene.bounds())
    scene.advance(1 / 30)
    renderer.update()                   # palettes -> one compute dispatch
    image = renderer.render_image()     # (540, 960, 3) uint8, top row first
    renderer.release()

The viewer drives the same object with a window::

    renderer = SceneRenderer(ctx, scene, window_size)     # ctx from wrap_current()
    renderer.resize(w, h)               # on a framebuffer-size event
    renderer.update(form)               # once a frame after scene.advance(dt)
    renderer.draw(ctx.screen)           # any moderngl.Framebuffer; None = offscreen target

API (attributes are plain values the caller may set any time):

* ``camera`` (:class:`engine.gpu.camera.Camera`), ``light_position`` (3,) float64
  world units, ``light_color`` / ``ambient_light`` linear RGB, ``background`` sRGB;
* ``show_axes`` (X red, Y green, Z blue, ``axes_length`` world units, default
  half the scene's extent), ``show_skeleton`` (joint-to-parent lines, yellow),
  ``wireframe``;
* ``skinning``: ``"gpu"`` (the compute pass) or ``"cpu"`` (the numpy path, its
  result written into the same VBO with ``buffer.write``): flip it live;
* ``update(form="absolute" | "incremental")``: reads every batch's palette into one
  staging array, uploads it, dispatches once, memory barrier. In the
  incremental form the output buffer is the input of the next call;
* ``draw(framebuffer=None)``: opaque parts (one draw per material part, all
  instances of a batch in it), then the transparent parts (``d < 1``) back to
  front with depth writes off, then the lines;
* ``render_image() -> (H, W, 3) uint8``: draw into the offscreen target (4x MSAA
  where the driver allows), resolve, read back;
* ``read_positions(batch) / read_normals(batch) -> (N, V, 3) float32``: the GPU output;
* ``release()``: frees every GL object the renderer created. It owns them all;
  Model, Motion and Scene hold no GL handles.

Colour: textures are sRGB8_ALPHA8 (sampled linear), lighting is linear and the
fragment shader encodes to sRGB, so offscreen RGBA8 targets and window default
framebuffers give the same picture. Transparent parts blend in that encoded space.
"""
