"""The pure image-processing core of the AIIP: numpy and OpenCV, no I/O, no Zenoh."""
