"""The demo's characters: mannequins made of one smooth piece set per bone.

Each body part is a capsule or ellipsoid placed on the rest pose (T pose) of
the demo skeleton (:mod:`engine.demo.motions`) and put in the OBJ group named
after the joint that moves it, so the model binds to the skeleton by name
with no unbound group. Limbs are tapered capsules whose end spheres are
centred on the joints: when a joint turns, the sphere at it turns about its
own centre, so rigid parts meet without gaps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.demo import meshkit as mk
from engine.demo.motions import _OFFSETS, _PARENTS, SKELETON


def rest_positions() -> dict[str, np.ndarray]:
    """Joint name -> (3,) rest-pose (T pose) position in cm, plus ``<name>_end``
    for End Sites."""
    pos = np.zeros((len(SKELETON), 3))
    for k, p in enumerate(_PARENTS.tolist()):
        pos[k] = _OFFSETS[k] if p < 0 else pos[p] + _OFFSETS[k]
    out = {j.name: pos[i] for i, j in enumerate(SKELETON)}
    for i, j in enumerate(SKELETON):
        if j.end_site is not None:
            out[f"{j.name}_end"] = pos[i] + np.asarray(j.end_site)
    return out


@dataclass(frozen=True)
class Style:
    """How one character looks: colours (linear RGB) and build."""

    name: str
    skin: tuple[float, float, float]
    shirt: tuple[float, float, float]
    pants: tuple[float, float, float]
    shoes: tuple[float, float, float]
    hair: tuple[float, float, float]
    girth: float = 1.0
    shoulders: float = 1.0
    long_sleeves: bool = False


STYLES = [
    Style("alex", (0.80, 0.55, 0.42), (0.70, 0.12, 0.10), (0.10, 0.14, 0.30),
          (0.05, 0.05, 0.05), (0.10, 0.06, 0.03)),
    Style("bea", (0.55, 0.36, 0.24), (0.95, 0.75, 0.10), (0.25, 0.25, 0.28),
          (0.60, 0.60, 0.62), (0.04, 0.03, 0.02), girth=0.92, shoulders=0.94),
    Style("chen", (0.85, 0.66, 0.52), (0.10, 0.45, 0.65), (0.75, 0.70, 0.60),
          (0.25, 0.12, 0.05), (0.02, 0.02, 0.02), girth=1.05, long_sleeves=True),
    Style("dara", (0.35, 0.22, 0.15), (0.20, 0.55, 0.25), (0.05, 0.05, 0.06),
          (0.80, 0.80, 0.80), (0.03, 0.02, 0.02), girth=1.12, shoulders=1.08),
]


def materials_of(style: Style) -> dict[str, dict]:
    """MTL values of a style, for :func:`engine.demo.meshkit.mtl_text`."""
    return {
        "skin": {"kd": style.skin, "ks": (0.12, 0.10, 0.09), "ns": 24.0},
        "shirt": {"kd": style.shirt, "ks": (0.05, 0.05, 0.05), "ns": 8.0},
        "pants": {"kd": style.pants, "ks": (0.06, 0.06, 0.06), "ns": 10.0},
        "shoes": {"kd": style.shoes, "ks": (0.40, 0.40, 0.40), "ns": 60.0},
        "hair": {"kd": style.hair, "ks": (0.20, 0.20, 0.20), "ns": 30.0},
        "eyes": {"kd": (0.02, 0.02, 0.03), "ks": (0.9, 0.9, 0.9), "ns": 120.0},
    }


def build_character(style: Style, detail: float = 1.0) -> mk.MeshBuilder:
    """The mesh of one character, ``detail`` scaling its tessellation."""
    p = rest_positions()
    g, sh = style.girth, style.shoulders
    b = mk.MeshBuilder(style.name)

    def seg(n: int) -> int:
        return max(6, int(round(n * detail / 2.0)) * 2)

    def limb(group, mat, a, c, r0, r1, n=20, rings=5, hint=(0.0, 0.0, 1.0), squash=(1.0, 1.0)):
        b.add(group, mat, mk.capsule(a, c, r0, r1, segments=seg(n), cap_rings=max(3, seg(rings)),
                                     body_rings=max(2, seg(4)), hint=hint, squash=squash))

    def blob(group, mat, centre, radii, n=24, rings=14, axis=(0.0, 1.0, 0.0), e=1.0,
             hint=(0.0, 0.0, 1.0)):
        b.add(group, mat, mk.ellipsoid(centre, radii, segments=seg(n), rings=seg(rings),
                                       axis=axis, hint=hint, exponent=e))

    # Torso: pelvis, abdomen and chest, wider than deep.
    hips = p["Hips"]
    blob("Hips", "pants", hips + (0, -3.0, -0.5), (15.5 * g, 11.5 * g, 12.0), n=28, rings=16,
         hint=(1.0, 0.0, 0.0), e=0.8)
    blob("Spine", "shirt", (p["Spine"] + p["Spine1"]) / 2 + (0, 1.0, 0), (14.5 * g, 10.5 * g, 13.0),
         n=28, rings=16, hint=(1.0, 0.0, 0.0), e=0.85)
    chest = p["Spine1"] + (0, 11.0, -0.5)
    blob("Spine1", "shirt", chest, (17.5 * g * sh, 11.5 * g, 14.5), n=32, rings=18,
         hint=(1.0, 0.0, 0.0), e=0.8)
    limb("Neck", "skin", p["Neck"] - (0, 2.0, 0), p["Head"] + (0, 1.0, 0), 5.0 * g, 4.6 * g, n=16)

    # Head with hair, nose and eyes so the viewer can tell where it faces.
    head = p["Head"] + (0, 9.0, 0.8)
    blob("Head", "skin", head, (8.8, 9.6, 11.2), n=28, rings=18)
    blob("Head", "hair", head + (0, 2.6, -1.7), (9.3, 10.0, 10.2), n=28, rings=16,
         axis=(0.0, 0.55, -1.0), hint=(1.0, 0.0, 0.0))
    blob("Head", "skin", head + (0, -1.2, 9.2), (1.4, 1.4, 2.8), n=10, rings=6,
         axis=(0.0, -0.4, 1.0), hint=(1.0, 0.0, 0.0))
    for sx in (-1.0, 1.0):
        blob("Head", "eyes", head + (3.2 * sx, 0.6, 8.9), (1.1, 1.1, 1.1), n=10, rings=6)
        blob("Head", "skin", head + (8.6 * sx, 0.0, 0.0), (1.4, 2.6, 1.8), n=10, rings=6)

    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        hint_arm = (0.0, 0.0, 1.0)
        # Legs.
        limb(f"{side}UpLeg", "pants", p[f"{side}UpLeg"], p[f"{side}Leg"], 7.8 * g, 5.6 * g, n=24)
        limb(f"{side}Leg", "pants", p[f"{side}Leg"], p[f"{side}Foot"], 5.4 * g, 4.0 * g, n=22)
        ankle = p[f"{side}Foot"]
        toe = p[f"{side}ToeBase"]
        limb(f"{side}Foot", "shoes", ankle + (0, -4.0, -4.5), toe + (0, 1.3, -1.0), 4.0, 3.8,
             n=20, hint=(1.0, 0.0, 0.0), squash=(1.05, 1.0))
        tip = p[f"{side}ToeBase_end"] + (0, 0.2, -2.6)
        limb(f"{side}ToeBase", "shoes", toe + (0, 0.2, 0.0), tip, 2.7, 2.4, n=16,
             hint=(1.0, 0.0, 0.0), squash=(1.2, 1.0))
        # Arms.
        limb(f"{side}Shoulder", "shirt", p[f"{side}Shoulder"] + (0, -1.0, 0), p[f"{side}Arm"],
             5.5 * g, 5.6 * g * sh, n=20, hint=hint_arm)
        sleeve = "shirt" if style.long_sleeves else "skin"
        limb(f"{side}Arm", "shirt", p[f"{side}Arm"], p[f"{side}ForeArm"], 5.2 * g, 4.2 * g, n=20,
             hint=hint_arm)
        limb(f"{side}ForeArm", sleeve, p[f"{side}ForeArm"], p[f"{side}Hand"], 4.0 * g, 2.9 * g,
             n=18, hint=hint_arm)
        hand = p[f"{side}Hand"]
        blob(f"{side}Hand", "skin", hand + (7.5 * sx, 0.0, 0.5), (4.4, 2.2, 8.0), n=16, rings=10,
             axis=(sx, 0.0, 0.0), hint=(0.0, 0.0, 1.0), e=0.85)
        blob(f"{side}Hand", "skin", hand + (3.5 * sx, -0.5, 4.0), (1.5, 1.5, 4.0), n=10, rings=6,
             axis=(sx * 0.6, -0.2, 0.8), hint=(0.0, 1.0, 0.0))
    return b
