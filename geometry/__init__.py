"""The shared geometry of the mission: cameras, the mission frame and WGS84, the ground (a plane, a
terrain, elevation files), surveyed landmarks and outlines of regions. It stands on ``bbcs`` (the
message models) and numpy, pymap3d, pyproj and rasterio; the simulator, the AIIP and the ground segment
all use it, and ``bbcs`` never imports it."""
