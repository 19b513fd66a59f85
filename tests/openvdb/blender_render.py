"""Render one of wisp's VDB frames in Blender with the default Principled
Volume, from the camera of scenes/sphere.toml's [render] table (y up), for a
look by eye. Not run by the tests (Blender is large); Debian's blender 3.4
reads the files through its OpenVDB 10.

usage: blender -b --factory-startup --python tests/openvdb/blender_render.py -- FRAME.vdb OUT.png
"""
import bpy, sys, mathutils
argv = sys.argv[sys.argv.index("--") + 1:]
vdb, out = argv[0], argv[1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.object.volume_import(filepath=vdb)
vol = bpy.context.selected_objects[0]
vol.data.grids.load()
print("grids:", [g.name for g in vol.data.grids], "bbox:", [tuple(round(c, 3) for c in v) for v in (vol.bound_box[0], vol.bound_box[6])])
mat = bpy.data.materials.new("smoke")
mat.use_nodes = True
nt = mat.node_tree
for n in list(nt.nodes):
    nt.nodes.remove(n)
pv = nt.nodes.new("ShaderNodeVolumePrincipled")  # defaults: Density 1, attribute "density"
o = nt.nodes.new("ShaderNodeOutputMaterial")
nt.links.new(pv.outputs["Volume"], o.inputs["Volume"])
vol.data.materials.append(mat)
scene = bpy.context.scene
cam_data = bpy.data.cameras.new("cam")
cam_data.sensor_fit = "VERTICAL"
cam_data.angle_y = 40 * 3.14159265 / 180
cam = bpy.data.objects.new("cam", cam_data)
scene.collection.objects.link(cam)
loc = mathutils.Vector((0.0, 0.3, 2.7))
target = mathutils.Vector((0.0, -0.05, 0.0))
cam.location = loc
f = (target - loc).normalized()
r = f.cross(mathutils.Vector((0, 1, 0))).normalized()
u = r.cross(f)
cam.rotation_euler = mathutils.Matrix((r, u, -f)).transposed().to_euler()
scene.camera = cam
sun = bpy.data.lights.new("sun", "SUN")
sun.energy = 4.0
so = bpy.data.objects.new("sun", sun)
so.rotation_euler = mathutils.Vector((1.0, 0.55, -0.3)).to_track_quat("-Z", "Y").to_euler()
scene.collection.objects.link(so)
world = bpy.data.worlds.new("w")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs[0].default_value = (0.05, 0.06, 0.08, 1)
scene.world = world
scene.render.engine = "CYCLES"
scene.cycles.samples = 32
scene.cycles.device = "CPU"
scene.cycles.use_denoising = False
scene.cycles.samples = 64
scene.render.resolution_x = 320
scene.render.resolution_y = 240
scene.render.filepath = out
bpy.ops.render.render(write_still=True)
