#!/usr/bin/python3
"""Reads an RTSTRUCT lungmps wrote with pydicom (a second, independent DICOM reader, as a planning
system's import would) and checks it against the CT series it references:

  check_rtstruct.py RTSTRUCT.dcm CT_SERIES_DIR ROI[,ROI...]

The SOP class is RT Structure Set Storage; the Frame of Reference, study and series are the CT's;
every referenced SOP instance is a slice of the series; each named ROI has CLOSED_PLANAR contours
whose points lie in the plane of the slice they reference, inside the series' extent. Prints one
line per ROI (contours, points) and exits 0, or prints what is wrong and exits 1.
Run with Debian's /usr/bin/python3 (package python3-pydicom)."""
import os
import sys

import pydicom

RT_STRUCT = "1.2.840.10008.5.1.4.1.1.481.3"


def fail(msg):
    print(f"check_rtstruct: {msg}")
    sys.exit(1)


def main():
    if len(sys.argv) != 4:
        fail("usage: check_rtstruct.py RTSTRUCT.dcm CT_SERIES_DIR ROI[,ROI...]")
    rs_path, ct_dir, wanted = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
    rs = pydicom.dcmread(rs_path)
    if rs.SOPClassUID != RT_STRUCT:
        fail(f"{rs_path}: SOP class {rs.SOPClassUID}, not RT Structure Set Storage")
    if rs.Modality != "RTSTRUCT":
        fail(f"{rs_path}: modality {rs.Modality}")
    slices = {}
    for name in sorted(os.listdir(ct_dir)):
        try:
            d = pydicom.dcmread(os.path.join(ct_dir, name), stop_before_pixels=True)
        except Exception:  # not a DICOM file
            continue
        if getattr(d, "Modality", "") == "CT":
            slices[d.SOPInstanceUID] = d
    if not slices:
        fail(f"{ct_dir}: no CT slices")
    ct = next(iter(slices.values()))
    if rs.StudyInstanceUID != ct.StudyInstanceUID:
        fail(f"{rs_path}: study {rs.StudyInstanceUID}, the CT's {ct.StudyInstanceUID}")
    refs = rs.ReferencedFrameOfReferenceSequence
    if refs[0].FrameOfReferenceUID != ct.FrameOfReferenceUID:
        fail(f"{rs_path}: frame of reference {refs[0].FrameOfReferenceUID}, the CT's {ct.FrameOfReferenceUID}")
    series = refs[0].RTReferencedStudySequence[0].RTReferencedSeriesSequence[0]
    if series.SeriesInstanceUID != ct.SeriesInstanceUID:
        fail(f"{rs_path}: series {series.SeriesInstanceUID}, the CT's {ct.SeriesInstanceUID}")
    listed = {c.ReferencedSOPInstanceUID for c in series.ContourImageSequence}
    if listed != set(slices):
        fail(f"{rs_path}: the contour image sequence lists {len(listed)} instances, the series has {len(slices)}")
    rows = ct.ImageOrientationPatient
    normal = [rows[1] * rows[5] - rows[2] * rows[4], rows[2] * rows[3] - rows[0] * rows[5], rows[0] * rows[4] - rows[1] * rows[3]]
    depth = lambda p: sum(float(a) * b for a, b in zip(p, normal))
    depths = sorted(depth(s.ImagePositionPatient) for s in slices.values())
    names = {r.ROINumber: r.ROIName for r in rs.StructureSetROISequence}
    for r in rs.StructureSetROISequence:
        if r.ReferencedFrameOfReferenceUID != ct.FrameOfReferenceUID:
            fail(f"{rs_path}: ROI {r.ROIName} in another frame of reference")
    found = {}
    for rc in rs.ROIContourSequence:
        name = names.get(rc.ReferencedROINumber)
        if name is None:
            fail(f"{rs_path}: a contour set refers to ROI number {rc.ReferencedROINumber}, which is not defined")
        contours, points = 0, 0
        for c in getattr(rc, "ContourSequence", []):
            if c.ContourGeometricType != "CLOSED_PLANAR":
                fail(f"{rs_path}: ROI {name}: a contour of type {c.ContourGeometricType}")
            data = [float(v) for v in c.ContourData]
            if len(data) != 3 * int(c.NumberOfContourPoints) or len(data) < 9:
                fail(f"{rs_path}: ROI {name}: {len(data)} coordinates for {c.NumberOfContourPoints} points")
            uid = c.ContourImageSequence[0].ReferencedSOPInstanceUID
            if uid not in slices:
                fail(f"{rs_path}: ROI {name}: a contour references {uid}, not a slice of the series")
            plane = depth(slices[uid].ImagePositionPatient)
            for i in range(0, len(data), 3):
                z = depth(data[i:i + 3])
                if abs(z - plane) > 1e-3:
                    fail(f"{rs_path}: ROI {name}: a point {z:.3f} mm off the plane of its slice ({plane:.3f} mm)")
                if z < depths[0] - 1e-3 or z > depths[-1] + 1e-3:
                    fail(f"{rs_path}: ROI {name}: a point outside the series")
            contours += 1
            points += len(data) // 3
        found[name] = (contours, points)
    for name in wanted:
        if name not in found or found[name][0] == 0:
            fail(f"{rs_path}: no contours for ROI {name} (ROIs: {', '.join(sorted(found))})")
        print(f"{name}: {found[name][0]} contours, {found[name][1]} points")
    print(f"pydicom {pydicom.__version__}: {rs_path} references {len(slices)} slices of series {ct.SeriesInstanceUID}")


if __name__ == "__main__":
    main()
