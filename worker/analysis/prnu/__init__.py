"""PRNU sensor fingerprints: which unit of a camera model took a photo.

Noise residuals by the wavelet denoiser of Lukáš, Fridrich & Goljan (2006)
(:mod:`.wavelet_denoise`) on a central sensor crop (:mod:`.geometry`,
:mod:`.residual`), the maximum-likelihood fingerprint of Chen et al. (2008)
(:mod:`.fingerprint`) freed of the patterns a model shares (:mod:`.linear_pattern`),
and the peak-to-correlation energy at zero shift of Goljan, Fridrich & Filler (2009)
(:mod:`.pce`). Pure numpy / scipy / PyWavelets / OpenCV code: no storage here.
"""
