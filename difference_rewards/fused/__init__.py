"""The fused kernels: the bar's steps and the rover's episodes and selection in C
(compiled on first use by ``build``), behind the learners' eager interfaces, which stay
the reference (``bar``, ``rover``); the numpy and torch generators' uniforms drawn in C
(``uniforms``, ``torch_uniforms``)."""
