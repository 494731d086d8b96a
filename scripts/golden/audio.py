"""Audio frontend fixtures: torchaudio.compliance.kaldi.fbank with AST's arguments, AST's pad/crop and
normalisation, and the Kaldi mel bank (tests/golden/audio_fbank_test.cpp reads them).

Each signal has two files (each < 300 KB):
audio_fbank_<case>.safetensors
  input      (n,)        the waveform, stored as F16 (its exact values, widened to float32, are the input)
  fbank      (m, 128)    kaldi.fbank in float32: AST's actual path. Its float32 FFT and mel weights
                         differ from exact arithmetic by up to ~2e-2 on bins far below a frame's peak
                         (the metadata records the gap), so the C++ test holds it to 1e-4 within
                         50 dB of each frame's maximum
  and for the odd-length sweep AST's dataloader applied to that fbank (pad with zeros at the end in
  the log domain or keep the first T frames, then (x - mean) / (2 std) with AudioSet's
  -4.2677393 / 4.5689974): ast_pad160 (160, 128), ast_crop64 (64, 128).
audio_fbank_<case>_f64.safetensors
  fbank      (m, 128)    the same torchaudio code run entirely in float64 (default dtype float64, so
                         the mel bank too): the rounding-free reference, stored as F32.
audio_mel_banks.safetensors: get_mel_banks(128, 512, 16000, 20, 0, ...) as (128, 256).
"""
import numpy as np
import torch
import torchaudio
import torchaudio.compliance.kaldi as kaldi

from golden import safetensors_io

SR = 16000
AUDIOSET_MEAN = -4.2677393
AUDIOSET_STD = 4.5689974


def ast_fbank(wave):
    """AST's call (src/dataloader.py::_wav2fbank), on a 1-d tensor."""
    return kaldi.fbank(wave.unsqueeze(0), htk_compat=True, sample_frequency=SR, use_energy=False,
                       window_type="hanning", num_mel_bins=128, dither=0.0, frame_shift=10)


def ast_pad_crop_normalise(fbank, target_length):
    """AST's dataloader after _wav2fbank (no SpecAugment: test mode)."""
    n_frames = fbank.shape[0]
    p = target_length - n_frames
    if p > 0:
        fbank = torch.nn.ZeroPad2d((0, 0, 0, p))(fbank)
    elif p < 0:
        fbank = fbank[0:target_length, :]
    return (fbank - AUDIOSET_MEAN) / (AUDIOSET_STD * 2)


def sweep(n, f0=50.0, f1=7900.0, amplitude=0.5):
    t = np.arange(n) / SR
    duration = n / SR
    k = np.log(f1 / f0)
    return amplitude * np.sin(2 * np.pi * f0 * duration / k * (np.exp(t / duration * k) - 1))


def click_train(n, rng):
    """Decaying 3 kHz and 900 Hz bursts every ~100 ms (jittered) over a quiet noise floor."""
    x = 1e-4 * rng.standard_normal(n)
    t = np.arange(400) / SR
    burst = 0.6 * np.exp(-t / 0.004) * np.sin(2 * np.pi * 3000 * t) + 0.2 * np.exp(-t / 0.01) * np.sin(2 * np.pi * 900 * t)
    start = 800
    while start + 400 <= n:
        x[start:start + 400] += burst
        start += 1600 + int(rng.integers(-300, 300))
    return x


def ast_fbank_float64(wave):
    """The same call with every tensor in float64 (get_mel_banks builds its tensors in the default dtype)."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        return ast_fbank(wave.double())
    finally:
        torch.set_default_dtype(old)


def write_case(out_dir, name, wave64, extra=None):
    wave16 = wave64.astype(np.float16)
    wave32 = torch.tensor(wave16.astype(np.float32))
    reference = ast_fbank_float64(wave32)
    fast = ast_fbank(wave32)
    tensors = {"input": torch.tensor(wave16), "fbank": fast}
    if extra:
        tensors.update(extra(fast))
    gap = float((fast.double() - reference).abs().max())
    metadata = {
        "generator": "scripts/golden/audio.py",
        "torch": torch.__version__, "torchaudio": torchaudio.__version__,
        "call": "kaldi.fbank(htk_compat=True, sample_frequency=16000, use_energy=False, window_type='hanning', "
                "num_mel_bins=128, dither=0.0, frame_shift=10)",
        "fbank_f32_vs_f64_max_abs": f"{gap:.3g}",
    }
    safetensors_io.save(out_dir / f"audio_fbank_{name}.safetensors", tensors, metadata={**metadata, "dtype": "float32"})
    safetensors_io.save(out_dir / f"audio_fbank_{name}_f64.safetensors", {"fbank": reference.float()},
                        metadata={**metadata, "dtype": "float64 (stored as F32)"})
    print(f"  audio_fbank_{name}: {len(wave16)} samples -> {tuple(reference.shape)}, "
          f"torchaudio float32 vs float64 max |diff| {gap:.3g}")


def generate(out_dir):
    rng = np.random.default_rng(20261212)
    write_case(out_dir, "noise_3s", rng.uniform(-0.5, 0.5, 3 * SR))
    write_case(out_dir, "clicks_3s", click_train(3 * SR, rng))
    write_case(out_dir, "sweep_3s", sweep(3 * SR))
    odd = int(round(1.2345 * SR))  # 19752 samples -> 121 frames
    write_case(out_dir, "sweep_odd", sweep(odd), extra=lambda fb: {
        "ast_pad160": ast_pad_crop_normalise(fb, 160).float(),
        "ast_crop64": ast_pad_crop_normalise(fb, 64).float(),
    })
    banks, _ = kaldi.get_mel_banks(128, 512, float(SR), 20.0, 0.0, 100.0, -500.0, 1.0)
    safetensors_io.save(out_dir / "audio_mel_banks.safetensors", {"mel_banks": banks.float()},
                        metadata={"generator": "scripts/golden/audio.py",
                                  "call": "get_mel_banks(128, 512, 16000, 20, 0, 100, -500, 1.0)"})
