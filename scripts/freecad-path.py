# FreeCAD 0.20 Path (the classical CAM) driven headless, for `make bench-cam` (docs/bench-cam.md).
# Run as   FCP_PART=part.stl FCP_OUT=part.nc freecadcmd -c "exec(open('scripts/freecad-path.py').read())"
# (not `freecadcmd script.py`: 0.20 runs a file argument again whenever a document is opened,
# which loading a tool bit does; ../shared/reference/freecad-path-notes.md). Environment:
#   FCP_PART   the part, a mesh in mm (STL/OBJ/OFF)
#   FCP_OUT    the LinuxCNC program to write; FCP_OUT.work.stl gets the part in the program's
#              work frame (the target for `cncnet sim --stock`), FCP_OUT.json what was made
#   FCP_TOOLS  the tool library (default posts/default.tools): its mills and drills, diameters,
#              flute lengths, feeds and speeds, the same as cncnet uses
#   FCP_MILL   the clearing mill's diameter (default 6); FCP_GRIP the vise's grip depth (5);
#              FCP_HOLDER the holders' projection below the gauge line (70, posts/default.tools)
#   FCP_CONVERT_S  give up when the mesh-to-solid conversion took longer (default 120 s)
# The job, top side only, a 3-axis program:
#   - the work zero is the stock's top centre (the part is moved there before anything else):
#     the convention of `cncnet sim --stock X,Y,Z`; the stock is the part's bounding box;
#   - Adaptive clearing (FreeCAD's defaults: StepOver 20 %, 5 degree helix entry, its finishing
#     profile pass, tool kept down in cleared areas; step-down one diameter, at most the flute
#     length) band by band between the heights of the part's upward flat faces, each band
#     clearing everything outside the part's shadow from above (what a 3-axis tool can reach);
#   - Drilling (G81) of the vertical round holes with the library drill of their diameter
#     (the tolerance cncnet's planner uses: D - max(0.05, 1 %) .. D + 0.01 mm): cylindrical faces
#     from PathScripts.drillableLib.getDrillableTargets, and, as a mesh has no cylinders, round
#     polygonal holes in the part's sections;
#   - nothing below the vise's jaws (the bottom grip depth of the stock, half a thin stock's
#     height) or deeper than the mill's stick-out, as cncnet's own plans;
#   - FreeCAD's linuxcnc post; a `G53 G0 Z0` is put before each M6 (the post changes tools at the
#     clearance height with no retract, which the simulator rightly calls an error).
import json
import math
import os
import sys
import time

import FreeCAD
import Mesh
import Part

t0 = time.time()
PART = os.environ["FCP_PART"]
OUT = os.environ["FCP_OUT"]
TOOLS = os.environ.get("FCP_TOOLS", "posts/default.tools")
MILL_D = float(os.environ.get("FCP_MILL", "6"))
GRIP = float(os.environ.get("FCP_GRIP", "5"))
HOLDER = float(os.environ.get("FCP_HOLDER", "70"))
CONVERT_S = float(os.environ.get("FCP_CONVERT_S", "120"))
V = FreeCAD.Vector


def fail(msg):
    sys.stderr.write("freecad-path: skipped: %s: %s\n" % (PART, msg))
    os._exit(2)


def log(msg):
    sys.stderr.write("freecad-path: %s (%.0f s)\n" % (msg, time.time() - t0))


# The tool library (docs/posts.md "Tool files"): T type diam length flutes max_doc feed plunge
# rpm [key=value ...] name.
tools = []
for line in open(TOOLS):
    w = line.split("#")[0].split()
    if len(w) < 9:
        continue
    t = dict(T=int(w[0]), type=w[1], d=float(w[2]), length=float(w[3]), feed=float(w[6]),
             plunge=float(w[7]), rpm=float(w[8]), flute=None)
    for kv in w[9:]:
        if kv.startswith("flute="):
            t["flute"] = float(kv[6:])
    tools.append(t)
mills = [t for t in tools if t["type"] == "mill"]
drills = [t for t in tools if t["type"] == "drill"]
mill = min(mills, key=lambda t: (abs(t["d"] - MILL_D), t["length"]))


def drill_for(d):
    ok = [t for t in drills if d - max(0.05, 0.01 * d) <= t["d"] <= d + 0.01]
    return min(ok, key=lambda t: abs(t["d"] - d)) if ok else None


# The part, moved so that its bounding box's top centre is the origin (the work zero).
mesh = Mesh.Mesh(PART)
bb = mesh.BoundBox
mesh.translate(-(bb.XMin + bb.XMax) / 2, -(bb.YMin + bb.YMax) / 2, -bb.ZMax)
mesh.write(OUT + ".work.stl")
bb = mesh.BoundBox
H = bb.ZLength
# The lowest the tip goes: above the vise's jaws, and no deeper than the mill's stick-out (its
# gauge length less the holder's projection) below the stock top, where its holder would meet
# the material left beside the cut.
vise_floor = -H + (GRIP if H >= 2 * GRIP else H / 2)
floor = max(vise_floor, -(mill["length"] - HOLDER) + 1)

# Mesh -> solid: one planar face per triangle, sewn, then coplanar faces merged (refine).
shape = Part.Shape()
shape.makeShapeFromMesh(mesh.Topology, 0.01)
try:
    solid = Part.makeSolid(Part.makeShell(shape.Faces)).removeSplitter()
except Exception as e:
    fail("mesh to solid failed: %s" % e)
if not solid.isValid():
    solid.fix(1e-4, 1e-4, 1e-4)  # OpenCASCADE's shape healing, once
if not solid.isValid() or solid.Volume <= 0:
    fail("mesh to solid: not a valid solid (volume %.1f)" % solid.Volume)
if time.time() - t0 > CONVERT_S:
    fail("mesh to solid took %.0f s, over the %.0f s bound (FCP_CONVERT_S)" % (time.time() - t0, CONVERT_S))
log("solid: %d faces, %.0f mm3" % (len(solid.Faces), solid.Volume))

doc = FreeCAD.newDocument("cam")
model = doc.addObject("Part::Feature", "Part")
model.Shape = solid
doc.recompute()

import PathScripts.PathJob as PathJob  # noqa: E402 (after the document exists)
import PathScripts.PathAdaptive as PathAdaptive  # noqa: E402
import PathScripts.PathDrilling as PathDrilling  # noqa: E402
import PathScripts.PathToolBit as PathToolBit  # noqa: E402
import PathScripts.PathToolController as PathToolController  # noqa: E402
import PathScripts.drillableLib as drillableLib  # noqa: E402
from PathScripts.post import linuxcnc_post  # noqa: E402

import PathScripts.PathUtils as PathUtils  # noqa: E402


def first_controller(obj, proxy, name=None):
    """With several tool controllers 0.20 asks the user (GUI) for one and fails headless: take
    the first; each operation's ToolController is set explicitly below."""
    return PathUtils.getToolControllers(obj, proxy)[0]


PathUtils.findToolController = first_controller
_generate = PathAdaptive.GenerateGCode


def generate_nonempty(op, obj, results, helix_d):
    """0.20's GenerateGCode writes nothing when the first region has no path (a region wholly
    cleared, e.g. the stock's outside around a part with a through cut-out): drop those."""
    return _generate(op, obj, [r for r in results if r["AdaptivePaths"]], helix_d)


PathAdaptive.GenerateGCode = generate_nonempty
job = PathJob.Create("Job", [model])
for tc in list(job.Tools.Group):  # the job's default tool controller: not one of ours
    job.Tools.removeObject(tc)
    doc.removeObject(tc.Name)
for k in ("ExtXneg", "ExtXpos", "ExtYneg", "ExtYpos", "ExtZneg", "ExtZpos"):
    setattr(job.Stock, k, 0)  # stock = the part's bounding box
doc.recompute()
SHAPES = "/usr/share/freecad/Mod/Path/Tools/Shape/"


def controller(t):
    """A tool controller for library tool t: its number, diameter, flutes, feeds and speed."""
    bit = PathToolBit.Factory.Create("T%d" % t["T"], SHAPES + ("endmill.fcstd" if t["type"] == "mill" else "drill.fcstd"))
    FreeCAD.setActiveDocument(doc.Name)  # loading a tool bit makes its shape the active document
    bit.Diameter = t["d"]
    if t["flute"] and hasattr(bit, "CuttingEdgeHeight"):
        bit.CuttingEdgeHeight = t["flute"]
    tc = PathToolController.Create("TC%d" % t["T"], bit, t["T"])
    tc.HorizFeed = FreeCAD.Units.Quantity("%g mm/min" % t["feed"])
    tc.VertFeed = FreeCAD.Units.Quantity("%g mm/min" % t["plunge"])
    tc.SpindleSpeed = t["rpm"]
    job.Proxy.addToolController(tc)
    return tc


# Heights: every upward flat face below the stock top, and the floor; deepest last.
ups = set()
for f in solid.Faces:
    if isinstance(f.Surface, Part.Plane) and f.BoundBox.ZLength < 1e-6:
        n = f.normalAt(*f.Surface.parameter(f.CenterOfMass))
        zf = round(f.BoundBox.ZMin, 3)
        if n.z > 0.999 and floor < zf < -1e-3:
            ups.add(zf)
levels = sorted(ups, reverse=True) + [round(floor, 3)]


def section(h):
    """The part's cross-section at height h as faces at z = 0."""
    wires = solid.slice(V(0, 0, 1), h)
    closed = [w for w in wires if w.isClosed()]
    if len(closed) < len(wires):
        log("section at %.3f: %d of %d wires not closed, left out" % (h, len(wires) - len(closed), len(wires)))
    if not closed:
        return []
    try:
        f = Part.makeFace(closed, "Part::FaceMakerBullseye")
    except Exception as e:
        log("section at %.3f: no face (%s), left out" % (h, e))
        return []
    f.translate(V(0, 0, -h))
    return f.Faces


# The shadow from above of everything over each level: the union of the sections just above
# every level at or over it and just below every level over it (and half way between).
shadows = []
acc = None
prev = 0.0
for z in levels:
    for h in (prev - 2e-3, (prev + z) / 2, z + 2e-3):
        for f in section(h):
            acc = f if acc is None else acc.fuse(f)
    if acc is not None:
        acc = acc.removeSplitter()
    shadows.append(acc)
    prev = z
log("levels %s" % ", ".join("%.2f" % z for z in levels))


# Holes: round inner boundaries of the shadows (polygons fitted with a circle) and the model's
# cylindrical faces; each with its top (the level where it opens) and bottom (where the solid
# closes it along its axis, or the floor).
def bottom_at(x, y, top):
    e = Part.makeLine(V(x, y, top - 1e-3), V(x, y, -H - 1))
    zs = [v.Point.z for v in solid.section(e).Vertexes]
    return max([z for z in zs if z < top - 1e-3] or [-H])


holes = {}
for z, sh in zip(levels, shadows):
    for face in (sh.Faces if sh else []):
        for w in face.Wires[1:]:
            pts = [v.Point for v in w.Vertexes]
            if len(pts) < 8:
                continue
            c = sum(pts, V()) * (1.0 / len(pts))
            rs = [math.hypot(p.x - c.x, p.y - c.y) for p in pts]
            r = sum(rs) / len(rs)
            if max(rs) - min(rs) > max(0.02, 0.02 * r):
                continue
            key = (round(c.x, 2), round(c.y, 2))
            if key not in holes:
                holes[key] = dict(x=c.x, y=c.y, d=2 * r, top=z, wire=w.copy())
for base, sub in drillableLib.getDrillableTargets(model):
    f = base.Shape.getElement(sub)
    c = f.Surface.Center
    key = (round(c.x, 2), round(c.y, 2))
    if key not in holes:
        holes[key] = dict(x=c.x, y=c.y, d=2 * f.Surface.Radius, top=f.BoundBox.ZMax, wire=None)
drilled = []
for h in holes.values():
    t = drill_for(h["d"])
    if t:
        h["tool"] = t
        # no deeper than the jaws' top, nor than the drill's flutes or stick-out reach
        reach = min(t["flute"] or 1e9, t["length"] - HOLDER - 1)
        h["bottom"] = max(bottom_at(h["x"], h["y"], h["top"]), vise_floor, h["top"] - reach)
        drilled.append(h)


def fill(face):
    """The shadow face with the drilled holes closed (Adaptive leaves them to the drills)."""
    keep = [face.Wires[0]]
    for w in face.Wires[1:]:
        cw = w.CenterOfMass if hasattr(w, "CenterOfMass") else None
        if not any(cw and math.hypot(cw.x - h["x"], cw.y - h["y"]) < 0.05 for h in drilled):
            keep.append(w)
    if len(keep) == len(face.Wires):
        return face
    try:
        return Part.makeFace(keep, "Part::FaceMakerBullseye")
    except Exception:
        return face


# Adaptive clearing, band by band: from the level above down to this one, outside its shadow.
ops = []
tc_mill = controller(mill)
stepdown = min(mill["d"], mill["flute"] or mill["d"])
prev = 0.0
for i, (z, sh) in enumerate(zip(levels, shadows)):
    if sh is None:
        continue
    region = Part.makeCompound([fill(f) for f in sh.Faces if f.Area > 1e-3])
    if not region.Faces:
        continue
    region.translate(V(0, 0, z))
    src = doc.addObject("Part::Feature", "Shadow%d" % i)
    src.Shape = region
    op = PathAdaptive.Create("Adaptive%d" % i, parentJob=job)
    op.ToolController = tc_mill  # explicit: the lookup asks the user when there are several
    op.Base = [(src, ["Face%d" % (k + 1) for k in range(len(region.Faces))])]
    op.Side = "Outside"  # clear the stock outside the shadow (its holes included)
    op.OperationType = "Clearing"
    op.setExpression("StartDepth", None)
    op.setExpression("FinalDepth", None)
    op.setExpression("StepDown", None)
    op.StartDepth = prev
    op.FinalDepth = z
    op.StepDown = stepdown
    doc.recompute()
    if len(op.Path.Commands) > 2:
        ops.append(op)
    else:
        log("level %.2f: Adaptive made no path" % z)
    prev = z

# Drilling, one operation per drill and depth.
groups = {}
for h in drilled:
    groups.setdefault((h["tool"]["T"], round(h["top"], 3), round(h["bottom"], 3)), []).append(h)
tcs = {}
for (T, top, bot), hs_ in sorted(groups.items()):
    t = next(x for x in drills if x["T"] == T)
    if T not in tcs:
        tcs[T] = controller(t)
    # not PathDrilling.Create: it looks for holes in the job's model before the op has one
    op = doc.addObject("Path::FeaturePython", "Drill%d_%d" % (T, len(ops)))
    op.Proxy = PathDrilling.ObjectDrilling(op, op.Name, job)
    op.ToolController = tcs[T]
    op.Base = []
    op.Locations = [V(h["x"], h["y"], 0) for h in hs_]
    for k in ("StartDepth", "FinalDepth"):
        op.setExpression(k, None)
    op.StartDepth = top
    op.FinalDepth = bot
    doc.recompute()
    ops.append(op)

# Post: each operation after its tool controller when the tool changes.
post, cur = [], None
for op in ops:
    if op.ToolController is not cur:
        post.append(op.ToolController)
        cur = op.ToolController
    post.append(op)
linuxcnc_post.export(post, OUT + ".tmp", "--no-show-editor --precision=3")
lines = []
for line in open(OUT + ".tmp"):
    if line.lstrip().startswith("M6"):
        lines.append("G53 G0 Z0\n")  # retract to the machine's Z top before the tool change
    lines.append(line)
open(OUT + ".tmp", "w").write("".join(lines))
os.replace(OUT + ".tmp", OUT)
info = dict(part=PART, mill=mill["T"], mill_d=mill["d"], stepdown=stepdown, floor=floor,
            levels=levels, holes_found=len(holes), holes_drilled=len(drilled),
            stock=[bb.XLength, bb.YLength, bb.ZLength], ops=len(ops), seconds=time.time() - t0)
json.dump(info, open(OUT + ".json", "w"))
log("wrote %s: %d operations, %d of %d holes drilled" % (OUT, len(ops), len(drilled), len(holes)))
os._exit(0)
