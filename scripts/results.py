#!/usr/bin/env python3
"""make results: runs every shared case, the phantom cases, the verification cases and the bench,
and writes docs/results.md (each figure with the command that reproduces it) and the README's table
of worked examples (between <!-- results:begin --> and <!-- results:end -->), so that the figures a
user reads are the ones the code gives today. Runs in out/results/ (about 10 minutes on 2 cores);
a case whose data is absent is listed as not measured.

Usage: scripts/results.py [--bin build/bin] [--data ../shared/data] [--out out/results]
"""
import argparse
import csv
import datetime
import json
import os
import platform
import subprocess
import sys
import time

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))


def sh(cmd, log):
    """Runs a shell command from the repository root, its output to log; returns (exit code, seconds)."""
    t0 = time.time()
    with open(log, "w") as f:
        rc = subprocess.call(cmd, shell=True, cwd=REPO, stdout=f, stderr=subprocess.STDOUT)
    return rc, time.time() - t0


def load(path):
    with open(path) as f:
        return json.load(f)


class Results:
    def __init__(self, args):
        self.bin = os.path.abspath(args.bin)
        self.data = os.path.abspath(args.data)
        self.out = os.path.abspath(args.out)
        self.sections = []  # (title, rows of (figure, value, command))
        self.readme = []    # (input, command, figure)
        os.makedirs(self.out, exist_ok=True)

    def have(self, rel):
        return os.path.exists(os.path.join(self.data, rel))

    def run(self, name, vars_):
        """make run with vars_ into out/<name>; the report or None (and why)."""
        out = os.path.join(self.out, name)
        cmd = f"make --no-print-directory -f pipeline/workflow.mk run BIN={self.bin} THREADS=2 {vars_} OUT={out}"
        rc, secs = sh(cmd, out + ".log")
        if rc != 0:
            return None, secs, f"failed (exit {rc}, see {out}.log)"
        return load(os.path.join(out, "compare", "report.json")), secs, None

    def section(self, title, rows):
        self.sections.append((title, rows))

    @staticmethod
    def lm(rep):
        return rep["landmarks"]["error_mm"]["mean"], rep["landmarks"]["no_motion_mm"]["mean"]

    def drives(self, title, case, base_vars, display, readme_input=None, drives=("", "surface"), readme_predict=None):
        """One case through its default drive and the others asked: landmark error, wall time, peak memory.
        readme_predict: the README's input for the predictive drive's row, which goes before the default's."""
        rows = []
        first = len(self.readme)
        for d in drives:
            rep, secs, why = self.run(case + ("_" + d if d else ""), base_vars + (f" DRIVE={d}" if d else "") + (" ALLOW_DRIFT=1" if d else ""))
            shown = display + (f" DRIVE={d}" if d else "")
            label = f"drive {d}" if d else "the default drive"
            if rep is None:
                rows.append((label, why, shown))
                continue
            e, none = self.lm(rep)
            mem = max(rep.get("stage_peak_resident_mb", {}).values() or [0])
            rows.append((label + " (mean landmark error; no motion)", f"{e:.2f} mm ({none:.2f} mm); {secs:.0f} s, peak {mem:.0f} MB", shown))
            if not d and readme_input:
                self.readme.append((readme_input, f"`{display}`", f"{e:.2f} mm ({none:.2f} mm)"))
            if d == "predict" and readme_predict:
                head, _, tail = display.partition(" OUT=")
                self.readme.insert(first, (readme_predict, f"`{head} DRIVE={d} OUT={tail}-{d}`", f"{e:.2f} mm ({none:.2f} mm)"))
            if not d and "alignment" in rep and "landmarks" in rep["alignment"]:
                al = rep["alignment"]["landmarks"]
                rows.append(("the global maps alone (lungmps-align)", f"{al.get('affine_mm_mean', float('nan')):.2f} mm", shown))
        self.section(title, rows)

    def shared_cases(self):
        d = self.data
        dl = "dirlab-4dct-case1"
        if self.have(dl):
            v = f"CT={d}/{dl}/case1_exhale_ct.nii.gz END_CT={d}/{dl}/case1_inhale_ct.nii.gz LANDMARKS={d}/{dl}/case1_landmarks_mm.csv"
            disp = (f"make run CT=.../case1_exhale_ct.nii.gz END_CT=.../case1_inhale_ct.nii.gz "
                    f"LANDMARKS=.../case1_landmarks_mm.csv OUT=out/dirlab1")
            self.drives("DIR-Lab case 1 (4D-CT, 150 expert points)", "dirlab", v, disp, "two CTs of a 4D-CT (DIR-Lab case 1)",
                        ("", "surface", "aligned", "predict"),
                        "a prediction from the exhale CT and one amplitude (DIR-Lab case 1: the inhale lungs' volume change)")
        else:
            self.section("DIR-Lab case 1", [("all", "not measured: the shared data is absent", "")])
        l2 = "learn2reg-lungct-012"
        if self.have(l2):
            v = (f"LABELS={d}/{l2}/case_012_exp.nii.gz END_LABELS={d}/{l2}/case_012_insp.nii.gz LANDMARKS={d}/{l2}/case_012.csv "
                 "LANDMARKS_VOXELS=1 OPEN=superior OPEN_DEPTH_MM=30")
            disp = ("make run LABELS=.../case_012_exp.nii.gz END_LABELS=.../case_012_insp.nii.gz LANDMARKS=.../case_012.csv "
                    "LANDMARKS_VOXELS=1 OPEN=superior OPEN_DEPTH_MM=30 OUT=out/l2r")
            self.drives("Learn2Reg case 12 (lung masks, 2,115 points)", "learn2reg", v, disp, "two lung masks (Learn2Reg case 12)",
                        ("", "surface", "predict"))
        el = "elastix-3dct-lung"
        if self.have(el):
            v = (f"LABELS={d}/{el}/3DCT_lung_baseline_mask.mha END_LABELS={d}/{el}/3DCT_lung_followup_mask.mha "
                 f"LANDMARKS={d}/{el}/3DCT_lung_landmarks_mm.csv")
            disp = ("make run LABELS=.../3DCT_lung_baseline_mask.mha END_LABELS=.../3DCT_lung_followup_mask.mha "
                    "LANDMARKS=.../3DCT_lung_landmarks_mm.csv OUT=out/elastix")
            self.drives("elastix lung pair (two breath-hold masks, 51 points)", "elastix", v, disp, "two breath-hold masks (elastix lung pair)")
        tc = "tcia-lung-dx-a0001/dicom"
        if self.have(tc):
            out = os.path.join(self.out, "tcia")
            cmd = f"{self.bin}/lungmps-segment --ct {d}/{tc} --tumor-seed 45,200,-201 --out {out} --threads 2"
            rc, secs = sh(cmd, out + ".log")
            if rc == 0:
                s = load(os.path.join(out, "segment.json"))["results"]["labels"]
                ml = {k: v.get("volume_ml", 0) for k, v in s.items() if isinstance(v, dict)}
                self.section("TCIA Lung-PET-CT-Dx A0001 (a DICOM series with a tumor)",
                             [("right / left lung, airways, tumor", " / ".join(f"{ml.get(k, 0):.0f} ml" for k in
                                                                                ("right_lung", "left_lung", "airways", "tumor")) + f"; {secs:.0f} s",
                               "lungmps-segment --ct .../tcia-lung-dx-a0001/dicom --tumor-seed 45,200,-201 --out out/tcia")])

    def phantom_cases(self):
        rep, secs, why = self.run("demo", "CT=sample_ct/exhale_ct.nii.gz END_CT=sample_ct/inhale_ct.nii.gz "
                                  "COMPARE_LABELS=sample_ct/inhale_labels.nii.gz LANDMARKS=sample_ct/landmarks.csv DRIVE=aligned")
        rows = []
        if rep:
            e, none = self.lm(rep)
            self.readme.insert(0, ("the phantom's two CTs", "`make demo`", f"{e:.2f} mm ({none:.2f} mm)"))
            t = rep.get("tumor", {})
            rows.append(("mean landmark error (no motion)", f"{e:.2f} mm ({none:.2f} mm); {secs:.0f} s", "make demo"))
            if "centroid_error_norm_mm" in t:
                rows.append(("tumor centroid error: warped labels (its particles)",
                             f"{t['centroid_error_norm_mm']:.2f} mm ({t.get('centroid_error_particles_norm_mm', float('nan')):.2f} mm)", "make demo"))
            lab = rep.get("labels", {})
            rows.append(("Dice right / left lung", f"{lab['right_lung']['dice_simulated_vs_end']:.3f} / {lab['left_lung']['dice_simulated_vs_end']:.3f}",
                         "make demo"))
        else:
            rows.append(("make demo", why, "make demo"))
        rep, secs, why = self.run("demo_surface", "CT=sample_ct/exhale_ct.nii.gz END_CT=sample_ct/inhale_ct.nii.gz "
                                  "COMPARE_LABELS=sample_ct/inhale_labels.nii.gz LANDMARKS=sample_ct/landmarks.csv DRIVE=surface")
        if rep:
            e, none = self.lm(rep)
            rows.append(("drive surface: mean landmark error", f"{e:.2f} mm", "make demo DRIVE=surface"))
        rep, secs, why = self.run("demo_predict", "CT=sample_ct/exhale_ct.nii.gz END_CT=sample_ct/inhale_ct.nii.gz "
                                  "COMPARE_LABELS=sample_ct/inhale_labels.nii.gz LANDMARKS=sample_ct/landmarks.csv DRIVE=predict")
        if rep:
            e, none = self.lm(rep)
            t = rep.get("tumor", {})
            rows.append(("drive predict: mean landmark error; tumor centroid error: warped labels (its particles)",
                         f"{e:.2f} mm; {t.get('centroid_error_norm_mm', float('nan')):.2f} mm "
                         f"({t.get('centroid_error_particles_norm_mm', float('nan')):.2f} mm)", "make demo DRIVE=predict"))
        else:
            rows.append(("make demo DRIVE=predict", why, "make demo DRIVE=predict"))
        self.section("sample_ct (the phantom: two CTs, 1,203 true points)", rows)
        # Large breath-hold motion: the phantom with the diaphragm 70 mm down and the patient moved on the table.
        params = os.path.join(self.out, "large_motion.json")
        with open(params, "w") as f:
            json.dump({"spacing_mm": [3, 3, 3], "anatomy_scale": 0.85, "tumor_centre_mm": [72, 30, -42], "tumor_radius_mm": 12,
                       "diaphragm_descent_mm": 70, "ap_expansion_mm": 20, "lr_expansion_mm": 14, "table_shift_mm": [10, -20, 33],
                       "fov_z_mm": [-250, 215], "landmark_step_mm": 15}, f)
        ph = os.path.join(self.out, "large_motion")
        rc, _ = sh(f"{self.bin}/lungmps-phantom --params {params} --out {ph}", ph + ".log")
        rows = []
        if rc == 0:
            v = f"LABELS={ph}/exhale_labels.nii.gz END_LABELS={ph}/inhale_labels.nii.gz LANDMARKS={ph}/landmarks.csv"
            for d, sp in (("", "5"), ("", "3.5"), ("surface", "5")):
                rep, secs, why = self.run(f"large_motion_{d or 'aligned'}_{sp}", v + f" SPACING={sp}" + (f" DRIVE={d} ALLOW_DRIFT=1" if d else ""))
                if rep:
                    e, none = self.lm(rep)
                    drift = " (drifts against its targets)" if rep.get("drift") else ""
                    rows.append((f"{'drive ' + d if d else 'the default drive'} at {sp} mm", f"{e:.2f} mm ({none:.2f} mm){drift}; {secs:.0f} s",
                                 f"lungmps-phantom --params large_motion.json; make run LABELS= END_LABELS= LANDMARKS= SPACING={sp}" +
                                 (f" DRIVE={d}" if d else "")))
                else:
                    rows.append((f"drive {d or 'default'} at {sp} mm", why, ""))
        self.section("Large breath-hold motion (phantom: +66 / +68 % volume, a 39.8 mm table shift, 36.0 mm mean motion)", rows)

    def verification(self):
        rows = []
        for case, extra in (("creep_b", ""), ("bar", ""), ("cantilever", " --formulations mps_song")):
            out = os.path.join(self.out, "study_" + case)
            rc, secs = sh(f"{self.bin}/lungmps-study --case {case}{extra} --out {out}", out + ".log")
            if rc != 0:
                rows.append((case, f"failed (see {out}.log)", ""))
                continue
            with open(os.path.join(out, "study.csv")) as f:
                reference = ""
                body = []
                for line in f:
                    (body.append(line) if not line.startswith("#") else None)
                    if line.startswith("# reference:"):
                        reference = line[len("# reference:"):].strip()
            table = list(csv.DictReader(body))
            cols = list(table[0].keys())
            curve_col, res_col = cols[0], cols[1]
            errs = [c for c in cols if c.endswith("error")]
            last = {}
            for r in table:
                last[r[curve_col]] = r  # the finest resolution comes last
            for curve, r in last.items():
                figs = ", ".join(f"{c} {float(r[c]):.3g}" for c in errs)
                rows.append((f"{case}, {curve}, {r[res_col]} {res_col.replace('_', ' ')}", f"{figs}; {float(r['wall_s']):.2f} s",
                             f"lungmps-study --case {case}{extra}"))
            if reference:
                rows.append((f"{case}: the reference", reference, ""))
        self.section("Verification cases (the finest resolution of each curve; docs/study.md has the curves)", rows)

    def bench(self):
        out = os.path.join(self.out, "bench.csv")
        rc, secs = sh(f"{self.bin}/lungmps-bench {out} --only 'mps_song semi_implicit'", out + ".log")
        rows = []
        if rc == 0:
            with open(out) as f:
                for r in csv.DictReader(f):
                    rows.append((f"{r['case']}, {int(r['particles']):,} particles, {r['threads']} threads",
                                 f"{float(r['particle_steps_per_s']) / 1e6:.2f} M particle-steps/s, {r['bytes_per_particle']} bytes per particle",
                                 "lungmps-bench bench.csv --only 'mps_song semi_implicit'"))
        self.section("Bench (make bench has every formulation and integrator)", rows)

    def write(self):
        now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        lines = ["# Results", "",
                 f"Every figure below is what the code gives today, written by `make results` (`scripts/results.py`) on {now}, "
                 f"{platform.machine()}, {os.cpu_count()} cores; each with the command that reproduces it (`...` is `../shared/data/<case>`). "
                 "Run it again after a change: it rewrites this file and the README's table of worked examples.", ""]
        for title, rows in self.sections:
            lines += [f"## {title}", "", "| figure | value | command |", "|---|---|---|"]
            for fig, val, cmd in rows:
                cell = lambda t: t.replace("|", "\\|")
                lines.append(f"| {cell(fig)} | {cell(val)} | {('`' + cmd + '`') if cmd else ''} |")
            lines.append("")
        with open(os.path.join(REPO, "docs", "results.md"), "w") as f:
            f.write("\n".join(lines))
        readme = os.path.join(REPO, "README.md")
        with open(readme) as f:
            text = f.read()
        b, e = text.find("<!-- results:begin -->"), text.find("<!-- results:end -->")
        if b >= 0 and e > b and self.readme:
            block = ["<!-- results:begin -->", "| input | command | landmark error (no motion) |", "|---|---|---|"]
            block += [f"| {i} | {c} | {v} |" for i, c, v in self.readme]
            text = text[:b] + "\n".join(block) + "\n" + text[e:]
            with open(readme, "w") as f:
                f.write(text)
        print(f"results: docs/results.md and the README's table written ({sum(len(r) for _, r in self.sections)} figures)", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=os.path.join(REPO, "build", "bin"))
    ap.add_argument("--data", default=os.environ.get("LUNGMPS_SHARED_DATA", os.path.join(REPO, "..", "shared", "data")))
    ap.add_argument("--out", default=os.path.join(REPO, "out", "results"))
    args = ap.parse_args()
    r = Results(args)
    r.phantom_cases()
    r.shared_cases()
    r.verification()
    r.bench()
    r.write()


if __name__ == "__main__":
    main()
