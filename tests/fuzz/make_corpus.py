#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets into tests/fuzz/corpus/<target>/ (re-run to regenerate).

Small valid (and a few near-valid) inputs per target, so that fuzzing starts inside each format:
the repository's cfg/ files, tiny PNGs of every colour type / bit depth libpng is asked to convert, a few
JPEGs (baseline colour and gray, written by stb_image_write through a small C program), tiny 3DGS PLYs and
a few list lines. The dataset and trajectory targets read their first byte as a selector (see their sources).
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
CORPUS = os.path.join(HERE, "corpus")


def put(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def chunk(kind, payload):
    c = kind + payload
    return struct.pack(">I", len(payload)) + c + struct.pack(">I", zlib.crc32(c) & 0xFFFFFFFF)


def png(w, h, bit_depth, color_type, rows, interlace=0, plte=None, trns=None):
    raw = b"".join(b"\x00" + r for r in rows)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bit_depth, color_type, 0, 0, interlace))
    if plte:
        out += chunk(b"PLTE", plte)
    if trns:
        out += chunk(b"tRNS", trns)
    return out + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def images():
    w, h = 4, 3
    put("image", "rgb8.png", png(w, h, 8, 2, [bytes((x * 40 + y * 7 + c) % 256 for x in range(w) for c in range(3)) for y in range(h)]))
    put("image", "rgba8.png", png(w, h, 8, 6, [bytes((x * 50 + c * 9 + y) % 256 for x in range(w) for c in range(4)) for y in range(h)]))
    put("image", "gray8.png", png(w, h, 8, 0, [bytes((x * 60 + y) % 256 for x in range(w)) for y in range(h)]))
    put("image", "gray2.png", png(w, h, 2, 0, [bytes([0b00011011]) for _ in range(h)]))
    put("image", "grayalpha8.png", png(w, h, 8, 4, [bytes((x * 30 + c) % 256 for x in range(w) for c in range(2)) for y in range(h)]))
    put("image", "palette.png", png(w, h, 8, 3, [bytes(x % 2 for x in range(w)) for _ in range(h)],
                                    plte=b"\xff\x00\x00\x00\x00\xff", trns=b"\x80"))
    put("image", "rgb16.png", png(w, h, 16, 2, [b"".join(struct.pack(">HHH", x * 1000, y * 2000, 300) for x in range(w)) for y in range(h)]))
    depth = [b"".join(struct.pack(">H", 1000 + 100 * x + y) for x in range(w)) for y in range(h)]
    put("image", "depth16.png", png(w, h, 16, 0, depth))
    put("image", "depth16_interlaced.png", png(w, h, 16, 0, depth, interlace=1))
    put("image", "depth16_invalid.png", png(2, 1, 16, 0, [struct.pack(">HH", 0, 65535)]))
    # JPEGs from stb_image_write (the writer the project uses), via a small C program.
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "jpg.c")
        with open(src, "w") as f:
            f.write("""
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
int main(int argc, char** argv) {
  unsigned char px[8 * 6 * 3];
  for (int i = 0; i < 8 * 6 * 3; ++i) px[i] = (unsigned char)(i * 13);
  return !(stbi_write_jpg(argv[1], 8, 6, 3, px, 90) && stbi_write_jpg(argv[2], 8, 6, 1, px, 50) &&
           stbi_write_jpg(argv[3], 17, 9, 3, px, 75));
}
""")
        exe = os.path.join(tmp, "jpg")
        cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang-14")
        subprocess.run([cc, "-O1", "-o", exe, src, "-lm"], check=True)
        names = ["color_q90.jpg", "gray_q50.jpg", "color_17x9_q75.jpg"]
        outs = [os.path.join(tmp, n) for n in names]
        subprocess.run([exe] + outs, check=True)
        for n, o in zip(names, outs):
            with open(o, "rb") as f:
                put("image", n, f.read())


def ply(n, degree=0, kf=True, extra="", ascii_fmt=False):
    props = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    props += ["f_rest_%d" % i for i in range(3 * ((degree + 1) ** 2 - 1))]
    props += ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    head = "ply\nformat %s 1.0\ncomment tiny 3DGS map\nelement vertex %d\n" % (
        "ascii" if ascii_fmt else "binary_little_endian", n)
    head += "".join("property float %s\n" % p for p in props)
    if kf:
        head += "property int keyframe_id\n"
    head += extra + "end_header\n"
    body = b""
    for v in range(n):
        vals = [0.1 * v, 0.2, 1.0 + v, 0, 0, 0, 0.5, 0.4, 0.3] + [0.01] * (3 * ((degree + 1) ** 2 - 1))
        vals += [0.0, -4.0, -4.0, -4.0, 1.0, 0.0, 0.0, 0.0]
        body += struct.pack("<%df" % len(vals), *vals)
        if kf:
            body += struct.pack("<i", v)
    return head.encode() + body


def plys():
    put("ply_header", "deg0_2v_kf.ply", ply(2))
    put("ply_header", "deg1_1v.ply", ply(1, degree=1, kf=False))
    put("ply_header", "deg0_0v.ply", ply(0))
    put("ply_header", "deg0_face_element.ply", ply(1, extra="element face 0\nproperty list uchar int vertex_indices\n"))
    put("ply_header", "ascii.ply", ply(1, ascii_fmt=True))
    put("ply_header", "crlf.ply", ply(1).replace(b"\n", b"\r\n", 20))
    put("ply_header", "deg3_3v_kf.ply", ply(3, degree=3))


def texts():
    for f in sorted(os.listdir(os.path.join(ROOT, "cfg", "orb_slam3"))):
        shutil.copy(os.path.join(ROOT, "cfg", "orb_slam3", f), os.path.join(CORPUS, "camera_file", f))
    put("camera_file", "orbslam2_style.yaml",
        "%YAML:1.0\nCamera.fx:517.3\nCamera.fy: 516.5\nCamera.cx: 318.6\nCamera.cy: 255.3\nCamera.k1: 0.26\n"
        "Camera.width: 640\nCamera.height: 480\nCamera.fps: 30.0\nCamera.bf: 40.0\nCamera.RGB: 1\nThDepth: 40.0\n"
        "DepthMapFactor: 5000.0\nORBextractor.nFeatures: 1000\nORBextractor.scaleFactor: 1.2\n"
        "ORBextractor.nLevels: 8\nORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\nViewer.PointSize:2\n")
    for f in ["tum_baseline.yaml", "replica_tpd_cs.yaml", "sevenscenes_tpd_cs_ed.yaml", "synthetic_geo.yaml"]:
        shutil.copy(os.path.join(ROOT, "cfg", "gaussian_mapper", f), os.path.join(CORPUS, "mapper_options", f))
    put("mapper_options", "sections_only.yaml",
        "keyframes: {}\noptimization: {}\ndensification: {}\nseeding: {}\nerror_guided: {}\ntraining: {}\noutput: {}\n")
    tum = "# timestamp tx ty tz qx qy qz qw\n1305031102.175304 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248\n" \
          "1305031102.211214 1.3303,0.6256,1.6464,0.6579,0.6161,-0.2932,-0.3189\n"
    put("trajectory", "tum_sorted.txt", "\x03" + tum)
    put("trajectory", "tum_unsorted_dup.txt", "\x00" + "2.0 0 0 0 0 0 0 1\n1.0\t0 0 0 0 0 0 1\n1.0 1 2 3 0 0 0.7071068 0.7071068\n")
    put("trajectory", "pose_matrix.txt", "\x01" + "0 -1 0 0.5\n1 0 0 0.25\n0 0 1 1.5\n0 0 0 1\n")
    pose = " 1 0 0 0 0 1 0 0 0 0 1 0"
    put("keyframe_log", "two_frames.log",
        "geogs_keyframe_log 1\nframe 0 0\nkeyframe 0 0 0" + pose + " 500 500 319.5 239.5 640 480 1 2 2\n"
        "point 0 0.1 0.2 1.5 0.5 0.25 0.125 1.5\npoint 1 -0.1 0 2 1 1 1 0\nkeypoints 10 20 30.5 40.25\n"
        "outcome 1" + pose + "\nframe 1 0.033333333333333333\npose_update 1 1\npose 0 0 -1 0 0.5 1 0 0 0 0 0 1 0\n"
        "outcome 0" + pose + "\nmap_reset\nfinish\nkeyframe 1 1 0.033333333333333333" + pose +
        " 500 500 319.5 239.5 640 480 0 0 0\nkeypoints\ncamera_pose 0" + pose + "\nkeyframe_pose 0" + pose + "\nend\n")
    put("keyframe_log", "empty_run.log", "geogs_keyframe_log 1\nfinish\nend\n")
    seq = {
        0: "# timestamp filename\n1.00 rgb/0.png\n1.10 rgb/1.png\n",
        1: "1.01 depth/0.png\n1.11 depth/1.png\n",
        2: "0.9 0 0 0 0 0 0 1\n1.05 0.1 0 0 0 0 0 1\n1.2 0.2 0 0 0 0.0998334 0.9950042\n",
        3: "1.00 rgb/0.png 1.01 depth/0.png\n1.10 rgb/1.png 1.11 depth/1.png\n",
        4: "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n0 -1 0 0.1 1 0 0 0.2 0 0 1 0.3 0 0 0 1\n",
        5: "1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        6: "585 0 4\n0 585 3\n0 0 1\n",
    }
    names = ["tum_rgb", "tum_depth", "tum_groundtruth", "tum_assoc", "replica_traj", "seven_pose", "seven_intrinsics"]
    for k, text in seq.items():
        put("dataset_lists", names[k] + ".txt", bytes([k]) + text.encode())


def main():
    if os.path.isdir(CORPUS):
        shutil.rmtree(CORPUS)
    for t in ["camera_file", "mapper_options", "trajectory", "keyframe_log", "dataset_lists", "image", "ply_header"]:
        os.makedirs(os.path.join(CORPUS, t), exist_ok=True)
    images()
    plys()
    texts()
    total = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(CORPUS) for f in fs)
    print("corpus: %d bytes" % total)


if __name__ == "__main__":
    sys.exit(main())
