"""The page-flipping world's parameters and its MJCF, generated for a page size (dissertation §2.5.1).

World frame: z up; the page flips in the y–z plane about the binder's spine, an axis along x through
(y, z) = (0, spine height). The page starts flat toward +y; the robot (J2, J4, J6 of a JACO-class arm,
all axes along +x) stands on the +y side. Units: m, kg, s, N, rad.

What the robot grips and flips is a stack of ``sheets`` sheets (§2.5.2: "grips a pre-set stack of 20 pages"),
modelled as ``n_strips`` rigid strips joined by hinges. From the sheet's grammage rho_A (g/m^2), modulus E,
thickness t and the count n:

    m_stack = n rho_A W L_x                                   stack mass (kg)
    k       = n (E t^3 / 12) L_x / w_strip                    hinge stiffness (N m/rad)
    c       = n c_sheet                                       hinge damping (N m s/rad)
    t_stack = n t                                             stack thickness (m)

Loose sheets slide on each other as the stack bends, so the stack bends as n sheets side by side (n E t^3/12
per unit width), not as one board n t thick (n^3 times stiffer); each sheet carries its own share of mass and
internal damping. 80 g/m^2 paper, E ~ 4 GPa, t = 0.1 mm: one sheet k ~ 0.004 N m/rad (issue 3's measured
prototype), the 20-sheet stack 0.086 / 0.066 N m/rad (small / large), 96 / 124 g, 2 mm thick.
``tactrl/assets/page_flip/*.xml`` are this module's output for the two page sizes;
``python -m tactrl.envs._page_world`` rewrites them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..primitives import JACO_LIMITS_DEG, JACO_LINKS_M, PlanarArm

PAGE_WIDTHS_M = {"small": 0.2159, "large": 0.2794}  # §2.5.1: 8.5 in and 11 in flip widths (both 11 in long)
ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "page_flip"


@dataclass
class PageWorldParams:
    """Physics, geometry and protocol of the page world (units in the names)."""

    model_path: str = ""  # a scene file to load instead of generating one from these parameters
    page: str = "small"  # "small" (8.5 in) | "large" (11 in)
    page_length_m: float = 0.2794  # along the spine (11 in for both sizes)
    sheets: int = 20  # §2.5.2: the robot "grips a pre-set stack of 20 pages" and flips it (1: a single sheet)
    n_strips: int = 10
    paper_gsm: float = 80.0  # one sheet's areal density, g/m^2
    paper_modulus_pa: float = 4.0e9  # one sheet's Young's modulus
    paper_thickness_m: float = 1.0e-4  # one sheet's thickness
    sheet_hinge_damping_nms_per_rad: float = 2.0e-5  # one sheet's bending damping per hinge (x sheets)
    # ring binder: the stack turns on the rings with friction. 5e-3 (~5 % of the stack's gravity torque about the
    # spine at 1 rad/s) is measured: at a lone sheet's 2e-5 the 20-sheet stack flops past the vertical in a
    # semi-circular flip (P_dc jumps 17–27 counts against warping's 46–70), at 3e-3–1e-2 it turns smoothly (8–9)
    spine_damping_nms_per_rad: float = 5.0e-3
    strip_collision_thickness_m: float = 0.002  # = the 20-sheet stack's thickness (sheets * paper_thickness_m)
    paper_friction: float = 0.4
    # a binder holding the rest of the notebook. At 0.5 kg (the single-sheet world's) a warping flip of the
    # stack slides the binder 30–90 mm before the stack buckles; at 1.5 kg it stays put but for the yank
    binder_mass_kg: float = 1.5
    binder_thickness_m: float = 0.016
    overhang_m: float = 0.03  # page free edge beyond the binder board: room for the bottom finger
    support_friction: float = 0.3  # binder board on the support
    support_height_m: float = 0.15  # top of the support platform above the floor
    grasp_inset_m: float = 0.010  # pinch point from the page's free edge
    finger_clearance_m: float = 0.004  # pad face to page mid-plane with the fingers open
    pinch_depth_m: float = 0.005  # finger target past contact (force ~ kp * depth)
    # 5 N per finger: a stack is gripped firmer than a sheet. The flat pads hold the stack's bending moment up to
    # ~N x 6 mm; at 3 N the stack tips inside the pinch as its moment reverses passing the vertical (semi-circular
    # electrode jumps ~150 counts on the large page), and at the single-sheet world's 1.5 N a yank pulls the
    # stack out of the pinch instead of dragging the 1.5 kg binder
    finger_kp_n_per_m: float = 1000.0
    finger_damping_ns_per_m: float = 2.0
    arm_kp_nm_per_rad: list[float] = field(default_factory=lambda: [3000.0, 2000.0, 1000.0])
    arm_kv_nms_per_rad: list[float] = field(default_factory=lambda: [60.0, 40.0, 20.0])
    link_lengths_m: list[float] = field(default_factory=lambda: list(JACO_LINKS_M))
    shoulder_from_spine_m: list[float] = field(default_factory=lambda: [0.175, -0.14])
    limits_deg: list[list[float]] = field(default_factory=lambda: [list(r) for r in JACO_LIMITS_DEG])
    # 0.625 ms (16 substeps per 10 ms step), measured against 0.5 ms over 15 rollouts per family and page: the
    # same binder displacement (0.2 mm) and final page angles, tactile maxima within 20 %, every contrast and the
    # pinch kept, at 0.8x the physics; at 1 ms the semi-circle's lift-off electrode jump triples (29 -> 84)
    timestep_s: float = 0.000625
    control_hz: float = 100.0  # the BioTac's rate (§2.4.3)
    episode_steps: int = 600  # 6 s: a 4 s flip (issue 3 prototype), then holding
    settle_s: float = 0.3  # fingers close on the page at reset
    render_width: int = 480
    render_height: int = 360
    camera: str = "side"

    def __post_init__(self) -> None:
        if self.page not in PAGE_WIDTHS_M:
            raise ValueError(f"PageWorldParams.page must be one of {sorted(PAGE_WIDTHS_M)}, got {self.page!r}")
        for name in ("page_length_m", "paper_gsm", "paper_modulus_pa", "paper_thickness_m",
                     "strip_collision_thickness_m", "binder_mass_kg", "binder_thickness_m", "overhang_m",
                     "grasp_inset_m", "finger_clearance_m", "pinch_depth_m", "finger_kp_n_per_m", "timestep_s",
                     "control_hz", "support_height_m"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"PageWorldParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("sheet_hinge_damping_nms_per_rad", "spine_damping_nms_per_rad", "paper_friction", "support_friction",
                     "finger_damping_ns_per_m", "settle_s"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"PageWorldParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("sheets", "n_strips", "episode_steps", "render_width", "render_height"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PageWorldParams.{name} must be >= 1, got {getattr(self, name)!r}")
        if int(self.n_strips) < 2:
            raise ValueError(f"PageWorldParams.n_strips must be >= 2, got {self.n_strips}")
        for name in ("arm_kp_nm_per_rad", "arm_kv_nms_per_rad"):
            v = list(getattr(self, name))
            if len(v) != 3 or not all(float(x) >= 0 for x in v):
                raise ValueError(f"PageWorldParams.{name} must be 3 non-negative gains, got {v}")
        if len(self.shoulder_from_spine_m) != 2:
            raise ValueError(f"PageWorldParams.shoulder_from_spine_m must be (dy, dz) in m, got {self.shoulder_from_spine_m}")
        if not self.grasp_inset_m < self.strip_width_m:
            raise ValueError(f"PageWorldParams.grasp_inset_m must be below the strip width {self.strip_width_m:.4f} m, "
                             f"got {self.grasp_inset_m}")
        if not self.overhang_m < self.page_width_m / 2:
            raise ValueError(f"PageWorldParams.overhang_m must be below half the page width, got {self.overhang_m}")
        steps = 1.0 / (self.control_hz * self.timestep_s)
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"PageWorldParams: 1/(control_hz*timestep_s) = {steps:g} must be an integer")
        self.arm  # validates link lengths and limits  # noqa: B018

    # ------------------------------------------------------------------ derived
    @property
    def page_width_m(self) -> float:
        return PAGE_WIDTHS_M[self.page]

    @property
    def strip_width_m(self) -> float:
        return self.page_width_m / int(self.n_strips)

    @property
    def sheet_mass_kg(self) -> float:
        return self.paper_gsm * 1e-3 * self.page_width_m * self.page_length_m

    @property
    def stack_mass_kg(self) -> float:
        """m_stack = n rho_A W L_x: what the robot flips."""
        return int(self.sheets) * self.sheet_mass_kg

    @property
    def stack_thickness_m(self) -> float:
        return int(self.sheets) * self.paper_thickness_m

    @property
    def sheet_bending_stiffness_nm(self) -> float:
        """One sheet's plate bending stiffness E t^3 / 12 (N m, per unit width)."""
        return self.paper_modulus_pa * self.paper_thickness_m**3 / 12

    @property
    def stack_bending_stiffness_nm(self) -> float:
        """The stack's: n E t^3 / 12 (loose sheets bend side by side) (N m, per unit width)."""
        return int(self.sheets) * self.sheet_bending_stiffness_nm

    @property
    def hinge_stiffness_nm_per_rad(self) -> float:
        """k = n (E t^3 / 12) L_x / w_strip."""
        return self.stack_bending_stiffness_nm * self.page_length_m / self.strip_width_m

    @property
    def hinge_damping_nms_per_rad(self) -> float:
        """c = n c_sheet."""
        return int(self.sheets) * self.sheet_hinge_damping_nms_per_rad

    @property
    def spine_yz_m(self) -> tuple[float, float]:
        return (0.0, self.support_height_m + self.binder_thickness_m + self.strip_collision_thickness_m / 2)

    @property
    def step_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def substeps(self) -> int:
        return int(round(self.step_s / self.timestep_s))

    @property
    def arm(self) -> PlanarArm:
        c = self.spine_yz_m
        return PlanarArm(link_lengths_m=[float(v) for v in self.link_lengths_m],
                         shoulder_yz_m=[c[0] + float(self.shoulder_from_spine_m[0]),
                                        c[1] + float(self.shoulder_from_spine_m[1])],
                         limits_deg=[[float(a), float(b)] for a, b in self.limits_deg])

    def as_dict(self) -> dict:
        return asdict(self)


_PAIR = ('condim="6" friction="1.2 1.2 0.005 0.0005 0.0005" solref="0.002 1" solimp="0.95 0.99 0.001"')
_PAD = (0.006, 0.006, 0.0015)  # apical-tuft pad half sizes: along x, along the finger axis, thickness
_SKIN_R = 0.007  # BioTac skin radius (~14 mm across)


def _f(v: float) -> str:
    return f"{v:.6g}"


def page_flip_mjcf(p: PageWorldParams) -> str:
    """The model file (``page_flip.xml``) for ``p``: support, binder + page, arm + gripper, sensors."""
    W, Lx, n = p.page_width_m, p.page_length_m, int(p.n_strips)
    w = p.strip_width_m
    ht = p.strip_collision_thickness_m / 2
    hb = p.binder_thickness_m / 2
    zs = p.support_height_m
    board = W - p.overhang_m  # binder board half-width in y (spine in the middle, an open notebook)
    strip_mass = p.stack_mass_kg / n
    k = p.hinge_stiffness_nm_per_rad
    arm = p.arm
    l1, l2, l3 = arm.lengths
    sy, sz = arm.shoulder
    lim = arm.limits
    kp, kv = p.arm_kp_nm_per_rad, p.arm_kv_nms_per_rad
    g0 = p.finger_clearance_m
    pad_z = g0 + _PAD[2]  # finger body origin = pad centre, on the finger's closing axis
    skin_z = g0 + 2 * _PAD[2] - 0.0015 + _SKIN_R  # skin surface 1.5 mm behind the pad face
    close_travel = g0 - ht  # finger travel to touch the page
    out: list[str] = []
    a = out.append
    a("<!--")
    a("  Page-flipping world of dissertation §2.4.3 / §2.5.1, generated by tactrl.envs._page_world.page_flip_mjcf")
    a(f"  for the {p.page} page ({W * 1000:.1f} mm flip width), a stack of {int(p.sheets)} sheet(s) of {_f(p.paper_gsm)} g/m^2:")
    a(f"  {p.stack_mass_kg * 1000:.1f} g, hinges {p.hinge_stiffness_nm_per_rad:.4g} N m/rad. See README.md beside this file.")
    a("  Units: m, kg, s, N, rad.")
    a("-->")
    a('<mujoco model="tactrl_page_flip">')
    a('  <compiler angle="radian" autolimits="true"/>')
    a(f'  <option timestep="{_f(p.timestep_s)}" integrator="implicitfast" cone="elliptic" impratio="10"/>')
    a("  <default>")
    a('    <geom contype="0" conaffinity="0"/>')
    a('    <site group="3"/>')
    a('    <default class="arm"><geom type="capsule" rgba=".35 .37 .42 1"/>'
      '<joint type="hinge" axis="1 0 0" armature="0.05" damping="0.5"/></default>')
    a('    <default class="finger"><joint type="slide" damping="%s" armature="0.001"/></default>'
      % _f(p.finger_damping_ns_per_m))
    a("  </default>")
    a("  <worldbody>")
    a(f'    <geom name="support" type="box" pos="0 0 {_f(zs - 0.02)}" size="0.22 0.36 0.02" contype="1" '
      f'conaffinity="3" friction="{_f(p.support_friction)} 0.005 0.0001" rgba=".55 .5 .45 1"/>')
    a(f'    <body name="binder" pos="0 0 {_f(zs + hb)}">')
    a('      <freejoint name="binder"/>')
    a(f'      <geom name="binder_board" type="box" size="{_f(Lx / 2 + 0.01)} {_f(board)} {_f(hb)}" '
      f'mass="{_f(p.binder_mass_kg)}" contype="1" conaffinity="3" friction="{_f(p.support_friction)} 0.005 0.0001" '
      'rgba=".2 .3 .55 1"/>')
    a(f'      <geom name="binder_spine" type="cylinder" fromto="{_f(-Lx / 2 - 0.01)} 0 {_f(hb)} {_f(Lx / 2 + 0.01)} 0 {_f(hb)}" '
      'size="0.004" rgba=".75 .75 .78 1" mass="0"/>')
    for i, (mx, my) in enumerate(((-0.08, -board + 0.02), (0.08, -board + 0.02), (0.0, board - 0.02))):
        a(f'      <site name="marker_{i}" pos="{_f(mx)} {_f(my)} {_f(hb + 0.005)}" size="0.005" group="1" rgba=".9 .9 .9 1"/>')
    a(f'      <body name="strip_0" pos="0 0 {_f(hb + ht)}">')
    a(f'        <joint name="spine" type="hinge" axis="1 0 0" damping="{_f(p.spine_damping_nms_per_rad)}"/>')
    a('        <site name="page_spine" size="0.002"/>')
    indent = "        "
    for i in range(n):
        if i > 0:
            a(f'{indent}<body name="strip_{i}" pos="0 {_f(w)} 0">')
            indent += "  "
            a(f'{indent}<joint name="page_{i}" type="hinge" axis="1 0 0" stiffness="{_f(k)}" '
              f'damping="{_f(p.hinge_damping_nms_per_rad)}"/>')
        shade = 0.97 - 0.015 * (i % 2)
        a(f'{indent}<geom name="strip_{i}" type="box" pos="0 {_f(w / 2)} 0" size="{_f(Lx / 2)} {_f(w / 2)} {_f(ht)}" '
          f'mass="{_f(strip_mass)}" contype="2" conaffinity="0" condim="1" priority="1" friction="{_f(p.paper_friction)} 0.005 0.0001" '
          f'rgba="{shade:.3f} {shade:.3f} .93 1"/>')
    a(f'{indent}<site name="page_edge" pos="0 {_f(w)} 0" size="0.002"/>')
    for i in range(n - 1, 0, -1):
        indent = indent[:-2]
        a(f"{indent}</body>")
    a("      </body>")
    a("    </body>")
    # arm: J2 at the shoulder, links along local +y at q = 0; gripper local +y = approach direction
    a(f'    <body name="arm_base" pos="0 {_f(sy)} {_f(sz)}">')
    a('      <geom type="cylinder" size="0.05 0.03" euler="0 1.5708 0" rgba=".2 .2 .22 1"/>')
    a('      <body name="link1" childclass="arm" gravcomp="1">')
    a(f'        <joint name="J2" range="{_f(lim[0, 0])} {_f(lim[0, 1])}"/>')
    a(f'        <geom fromto="0 0 0 0 {_f(l1)} 0" size="0.045" mass="1.0"/>')
    a(f'        <body name="link2" pos="0 {_f(l1)} 0" gravcomp="1">')
    a(f'          <joint name="J4" range="{_f(lim[1, 0])} {_f(lim[1, 1])}"/>')
    a(f'          <geom fromto="0 0 0 0 {_f(l2)} 0" size="0.035" mass="0.8"/>')
    a(f'          <body name="link3" pos="0 {_f(l2)} 0" gravcomp="1">')
    a(f'            <joint name="J6" range="{_f(lim[2, 0])} {_f(lim[2, 1])}"/>')
    a(f'            <geom fromto="0 0 0 0 {_f(l3 - 0.045)} 0" size="0.03" mass="0.5"/>')
    a(f'            <body name="gripper" pos="0 {_f(l3)} 0" gravcomp="1">')
    a('              <site name="pinch" size="0.003" group="1" rgba="1 .2 .2 1"/>')
    a('              <geom type="box" pos="0 -0.035 0" size="0.02 0.008 0.022" mass="0.2" rgba=".3 .3 .32 1"/>')
    # finger "top" sits at local -z (world up at home, where the approach points along -y)
    for name, sign in (("top", -1.0), ("bottom", 1.0)):
        a(f'              <body name="finger_{name}" pos="0 0 {_f(sign * pad_z)}" childclass="finger" gravcomp="1">')
        a(f'                <joint name="finger_{name}" axis="0 0 {_f(-sign)}" range="{_f(-0.004)} {_f(close_travel + 0.008)}"/>')
        a(f'                <geom name="pad_{name}" type="box" size="{_f(_PAD[0])} {_f(_PAD[1])} {_f(_PAD[2])}" '
          'mass="0.01" rgba=".85 .7 .35 1"/>')
        zc = sign * (skin_z - pad_z)
        a(f'                <geom name="skin_{name}" type="capsule" fromto="0 -0.016 {_f(zc)} 0 0.004 {_f(zc)}" '
          f'size="{_f(_SKIN_R)}" mass="0.01" rgba=".85 .7 .35 .5"/>')
        a(f'                <geom name="nail_{name}" type="box" pos="0 -0.004 {_f(zc + sign * 0.0065)}" '
          'size="0.005 0.008 0.001" rgba=".9 .9 .85 1"/>')
        a(f'                <site name="biotac_{name}" pos="0 0 {_f(zc)}" size="0.002" group="1"/>')
        a(f'                <site name="touch_{name}" type="box" pos="0 -0.004 {_f(zc / 2)}" '
          f'size="0.01 0.02 {_f(abs(zc) / 2 + _SKIN_R + 0.002)}" rgba="0 0 0 0"/>')
        a("              </body>")
    a("            </body>")
    a("          </body>")
    a("        </body>")
    a("      </body>")
    a("    </body>")
    a("  </worldbody>")
    a("  <contact>")
    for name in ("top", "bottom"):
        for i in range(n):
            a(f'    <pair name="pad_{name}_strip_{i}" geom1="pad_{name}" geom2="strip_{i}" {_PAIR}/>')
        for g in ("binder_board", "support"):
            a(f'    <pair geom1="skin_{name}" geom2="{g}" condim="3" friction="0.8 0.8"/>')
            a(f'    <pair geom1="pad_{name}" geom2="{g}" condim="3" friction="0.8 0.8"/>')
    a("  </contact>")
    a("  <actuator>")
    for j, joint in enumerate(("J2", "J4", "J6")):
        a(f'    <position name="{joint}" joint="{joint}" kp="{_f(kp[j])}" ctrlrange="{_f(lim[j, 0])} {_f(lim[j, 1])}"/>')
    for j, joint in enumerate(("J2", "J4", "J6")):
        a(f'    <velocity name="{joint}_vel" joint="{joint}" kv="{_f(kv[j])}"/>')
    for name in ("top", "bottom"):
        a(f'    <position name="finger_{name}" joint="finger_{name}" kp="{_f(p.finger_kp_n_per_m)}"/>')
    a("  </actuator>")
    a("  <sensor>")
    for name in ("top", "bottom"):
        a(f'    <touch name="touch_{name}" site="touch_{name}"/>')
    a("  </sensor>")
    a("</mujoco>")
    return "\n".join(out) + "\n"


def page_flip_scene(model_file: str = "page_flip.xml") -> str:
    """``scene.xml``: includes the model, adds floor, lights and cameras."""
    return f"""<mujoco model="tactrl_page_flip_scene">
  <include file="{model_file}"/>
  <visual>
    <global offwidth="960" offheight="720"/>
    <headlight ambient=".4 .4 .4" diffuse=".6 .6 .6"/>
  </visual>
  <worldbody>
    <light name="key" pos="0.6 0.3 1.5" dir="-0.3 -0.1 -1" directional="true"/>
    <geom name="floor" type="plane" size="1.2 1.2 0.01" rgba=".8 .82 .8 1"/>
    <camera name="side" pos="1.3 0.05 0.42" xyaxes="0 1 0 -0.2 0 1" fovy="42"/>
    <camera name="persp" pos="0.9 0.9 0.8" xyaxes="-0.7 0.7 0 -0.35 -0.35 0.87" fovy="45"/>
  </worldbody>
</mujoco>
"""


def asset_files() -> dict[str, str]:
    """Every packaged page-world file, by name: the model and scene for each page size."""
    files = {}
    for page in PAGE_WIDTHS_M:
        suffix = "" if page == "small" else f"_{page}"
        files[f"page_flip{suffix}.xml"] = page_flip_mjcf(PageWorldParams(page=page))
        files[f"scene{suffix}.xml"] = page_flip_scene(f"page_flip{suffix}.xml")
    return files


def default_page_scene(page: str = "small") -> Path:
    if page not in PAGE_WIDTHS_M:
        raise ValueError(f"page must be one of {sorted(PAGE_WIDTHS_M)}, got {page!r}")
    return ASSET_DIR / ("scene.xml" if page == "small" else f"scene_{page}.xml")


def write_assets(directory: str | Path = ASSET_DIR) -> list[Path]:
    """(Re)write the packaged MJCF files from :func:`asset_files`."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in asset_files().items():
        path = directory / name
        path.write_text(text)
        paths.append(path)
    return paths


if __name__ == "__main__":  # pragma: no cover
    for path in write_assets():
        print(path)
