"""Decode a Lytro raw with PlenoptiCam, for tests/test_plenopticam_crosscheck.py.

Runs in .venv-crosscheck (PlenoptiCam's own environment), never in lfsynth's. Usage:
``python plenopticam_decode.py RAW WHITE PATCH OUT.npy``: both files are read by PlenoptiCam's
own LFP reader, the micro-lens centres are found on the white image, the raw is aligned
(devignetted, demosaiced, resampled) and its viewpoints extracted with ``PATCH`` × ``PATCH``
views; OUT.npy gets them as float32 [PATCH, PATCH, Y, X, 3] (PlenoptiCam's linear output).
Colour equalisation, refocusing and depth are off: only the decoding is compared.
"""

import os
import sys

import numpy as np
from plenopticam import lfp_aligner, lfp_calibrator, lfp_extractor, lfp_reader, misc
from plenopticam.cfg import PlenopticamConfig


def main(raw: str, white: str, patch: int, out: str) -> None:
    cfg = PlenopticamConfig()
    cfg.default_values()
    cfg.params[cfg.lfp_path] = os.path.abspath(raw)
    cfg.params[cfg.cal_path] = os.path.abspath(white)
    cfg.params[cfg.ptc_leng] = patch
    for option in (cfg.opt_refo, cfg.opt_dpth, cfg.opt_prnt, cfg.opt_colo):
        cfg.params[option] = False
    status = misc.PlenopticamStatus()
    white_reader = lfp_reader.LfpReader(cfg, status, lfp_path=os.path.abspath(white))
    white_reader.main()
    white_image = white_reader.lfp_img
    reader = lfp_reader.LfpReader(cfg, status)
    reader.main()
    misc.mkdir_p(cfg.exp_path, False)
    cfg.save_params()
    calibrator = lfp_calibrator.LfpCalibrator(white_image, cfg, status)
    calibrator.main()
    cfg = calibrator.cfg
    cfg.load_cal_data()
    aligner = lfp_aligner.LfpAligner(reader.lfp_img, cfg, status, white_image)
    aligner.main()
    lfp_calibrator.CaliFinder(cfg).main()
    extractor = lfp_extractor.LfpExtractor(aligner.lfp_img, cfg=cfg, sta=status)
    extractor.main()
    if status.error or extractor.vp_img_linear is None:
        sys.exit("PlenoptiCam gave no viewpoints")
    np.save(out, np.asarray(extractor.vp_img_linear, np.float32))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4])
