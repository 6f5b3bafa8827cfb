"""The LifeFish simulator core: plain Python + numpy, no bpy."""
