"""Extracts one layer of a layered fvr EXR through Blender's compositor (the path an artist
takes: an Image node on the multilayer file, one pass into the Composite output).

    blender -b --factory-startup --python tools/blender_layer.py -- IN.exr LAYER OUT.exr

Writes OUT.exr (32-bit float RGB, the pass in every channel, no view transform) and prints
the passes the Image node offers as `fvr-blender: passes: ...`. Exit status 1 when LAYER is not
among them. Used by tests/e2e_output.rs where Blender is installed.
"""
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:]
if len(args) != 3:
    print("usage: blender -b --python blender_layer.py -- IN.exr LAYER OUT.exr", file=sys.stderr)
    sys.exit(2)
src, layer, out = args
scene = bpy.context.scene
scene.use_nodes = True
tree = scene.node_tree
for n in list(tree.nodes):
    tree.nodes.remove(n)
image = bpy.data.images.load(src)
node = tree.nodes.new("CompositorNodeImage")
node.image = image
passes = [o.name for o in node.outputs if o.enabled]
print("fvr-blender: passes: " + ", ".join(passes))
if layer not in passes:
    print(f"fvr-blender: {src}: no pass {layer!r}", file=sys.stderr)
    sys.exit(1)
width = height = None
# The display window of the file (Blender renders the compositor at the scene's resolution).
import struct
with open(src, "rb") as f:
    header = f.read(1 << 16)
at = header.find(b"displayWindow\0box2i\0")
x0, y0, x1, y1 = struct.unpack_from("<iiii", header, at + len(b"displayWindow\0box2i\0") + 4)
width, height = x1 - x0 + 1, y1 - y0 + 1
comp = tree.nodes.new("CompositorNodeComposite")
comp.use_alpha = False
tree.links.new(node.outputs[layer], comp.inputs["Image"])
r = scene.render
r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
r.image_settings.file_format = "OPEN_EXR"
r.image_settings.color_depth = "32"
r.image_settings.color_mode = "RGB"
r.image_settings.exr_codec = "ZIP"
scene.view_settings.view_transform = "Standard"
scene.display_settings.display_device = "None"
r.filepath = out
r.use_compositing = True
r.use_sequencer = False
bpy.ops.render.render(write_still=True)
print(f"fvr-blender: wrote {out} ({width}x{height})")
