#!/usr/bin/env python3
"""Draw docs/img/rig-cutoff-sensitivity.svg from the cutoff runs' JSON (docs/reproduction.md).

Usage: python3 docs/bench/cutoff_figure.py   (from the repository root; standard library only)

Reads docs/bench/rig-cutoff-{25,50,200,400}.json (`lab-native table1 --plant rig --seeds 3
--delan-cutoff C --json`) and, for 100 rad/s, seeds 0-2 of docs/bench/table1-rig-seeds10.json; plots
each model's success rate over 90 trials with its 95 % Wilson interval, one panel per system.
"""
import json
import math
import os

BENCH = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(BENCH, "..", "img", "rig-cutoff-sensitivity.svg")
CUTOFFS = [25, 50, 100, 200, 400]
MODELS = [("analytic", "analytic", "#1f77b4"), ("sysid_paper", "SysID, paper-literal", "#d62728"),
          ("sysid", "SysID, base parameters", "#ff7f0e"), ("delan", "DeLaN", "#2ca02c")]
SYSTEMS = [("furuta", "Furuta (QUBE-Servo 2), rig plant"), ("cartpole", "Cartpole (IP02), rig plant")]


def wilson(k, n, z=1.959964):
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def cell(cutoff, system, model):
    """(successes, trials) over seeds 0-2."""
    name = "table1-rig-seeds10.json" if cutoff == 100 else f"rig-cutoff-{cutoff}.json"
    with open(os.path.join(BENCH, name)) as f:
        c = json.load(f)["table"][system]["rig"][model]
    seeds = [s for s in c["per_seed"] if s["seed"] < 3]
    return sum(s["successes"] for s in seeds), sum(s["trials"] for s in seeds)


def main():
    out = ['<svg xmlns="http://www.w3.org/2000/svg" width="900" height="380" font-family="sans-serif" font-size="12">',
           '<rect width="100%" height="100%" fill="white"/>']
    top, h, w = 50, 250, 360
    for p, (system, title) in enumerate(SYSTEMS):
        left = 70 + 430 * p
        out.append(f'<text x="{left + w / 2}" y="30" text-anchor="middle" font-size="14">{title}</text>')
        out.append(f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#444"/>')
        for i in range(5):
            y = top + h - h * i / 4
            out.append(f'<line x1="{left}" x2="{left + w}" y1="{y}" y2="{y}" stroke="#ddd"/>'
                       f'<text x="{left - 6}" y="{y + 4}" text-anchor="end">{i / 4:.2f}</text>')
        for j, c in enumerate(CUTOFFS):
            out.append(f'<text x="{left + 20 + 80 * j}" y="318" text-anchor="middle">{c}</text>')
        out.append(f'<text x="{left + w / 2}" y="336" text-anchor="middle">derivative filter cutoff (rad/s, log spaced)</text>')
        out.append(f'<text transform="translate({left - 52},{top + h / 2}) rotate(-90)" text-anchor="middle">'
                   'success rate (90 trials: 3 units × 30)</text>')
        for m, (model, _, colour) in enumerate(MODELS):
            pts = []
            for j, c in enumerate(CUTOFFS):
                k, n = cell(c, system, model)
                lo, hi = wilson(k, n)
                x = left + 14 + 80 * j + 4 * m
                y = lambda r: top + h - h * r
                out.append(f'<line x1="{x}" x2="{x}" y1="{y(lo):.1f}" y2="{y(hi):.1f}" stroke="{colour}" stroke-width="1.5"/>')
                pts.append((x, y(k / n)))
            out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" points="'
                       + " ".join(f"{x},{y:.1f}" for x, y in pts) + '"/>')
            out.extend(f'<circle cx="{x}" cy="{y:.1f}" r="3.5" fill="{colour}"/>' for x, y in pts)
    for m, (_, label, colour) in enumerate(MODELS):
        x = 70 + 210 * m
        out.append(f'<rect x="{x}" y="358" width="14" height="4" fill="{colour}"/><text x="{x + 20}" y="364">{label}</text>')
    out.append("</svg>")
    with open(OUT, "w") as f:
        f.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
