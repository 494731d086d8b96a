// `ipress spectrogram` (runs/spectrogram.h).
#include "ipress/runs/spectrogram.h"

#include <cstdio>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/data/hdf5.h"

namespace ipress::runs {

void write_spectrogram_h5(const std::string& path, const audio::Spectrogram& s) {
  if (s.frames <= 0 || s.bins <= 0 || s.values.size() != static_cast<size_t>(s.frames) * s.bins) {
    throw Error("write_spectrogram_h5: '" + path + "': empty or inconsistent spectrogram");
  }
  AtomicOutput out(path, "write_spectrogram_h5");
  {
    data::h5::File file = data::h5::File::create(out.tmp().string());
    data::h5::Dataset d = file.write_dataset<float>(
        "fbank", s.values, {static_cast<uint64_t>(s.frames), static_cast<uint64_t>(s.bins)});
    d.set_attr("schema", "ipress.spectrogram");
    d.set_attr("schema_version", 1);
    d.set_attr("sample_rate_hz", s.sample_rate_hz);
    d.set_attr("source_sample_rate_hz", s.source_sample_rate_hz);
    d.set_attr("norm_mean", static_cast<double>(s.stats.mean));
    d.set_attr("norm_std", static_cast<double>(s.stats.std));
    d.set_attr("frames_computed", s.frames_computed);
    d.set_attr("frame_shift_s", 0.010);
    file.close();
  }
  out.commit();
}

audio::Spectrogram spectrogram_file(const std::string& in_wav, const std::string& out_h5, const std::string& out_png,
                             const audio::SpectrogramOptions& options) {
  if (out_h5.empty() && out_png.empty()) throw Error("spectrogram: nothing to write (give an HDF5 and/or a PNG output)");
  const audio::Spectrogram s = audio::compute_spectrogram(audio::read_wav(in_wav), options, in_wav);
  // Encode first so that a failure leaves no file; if the PNG cannot be written after the HDF5
  // was, remove the HDF5 too (all or nothing).
  const std::vector<uint8_t> png = out_png.empty() ? std::vector<uint8_t>{} : audio::encode_spectrogram_png(s);
  if (!out_h5.empty()) write_spectrogram_h5(out_h5, s);
  if (!out_png.empty()) {
    try {
      write_bytes_atomic(out_png, png);
    } catch (const Error&) {
      if (!out_h5.empty()) std::remove(out_h5.c_str());
      throw;
    }
  }
  return s;
}

}  // namespace ipress::runs
