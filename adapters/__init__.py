"""Adapters: the command line, files, drawing; they use the engine, never the reverse."""

import os as _os

#: The most pixels a picture may decode to (a 100-megapixel photo fits). A small file can
#: declare a huge picture; OpenCV refuses one from its header, against
#: ``OPENCV_IO_MAX_IMAGE_PIXELS``, which it reads when it is imported: so it is set here,
#: before anything of ours imports cv2 (a value the user set wins).
MAX_IMAGE_PIXELS = 2**27
_os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(MAX_IMAGE_PIXELS))
