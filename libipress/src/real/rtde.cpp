#include "ipress/real/rtde.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "ipress/base/error.h"

namespace ipress::real::rtde {
namespace {

struct TypeRow {
  FieldType type;
  const char* name;
  size_t bytes;
  int count;
};

const TypeRow kTypes[] = {
    {FieldType::Bool, "BOOL", 1, 1},          {FieldType::Uint8, "UINT8", 1, 1},
    {FieldType::Uint32, "UINT32", 4, 1},      {FieldType::Uint64, "UINT64", 8, 1},
    {FieldType::Int32, "INT32", 4, 1},        {FieldType::Double, "DOUBLE", 8, 1},
    {FieldType::Vector3d, "VECTOR3D", 24, 3}, {FieldType::Vector6d, "VECTOR6D", 48, 6},
    {FieldType::Vector6Int32, "VECTOR6INT32", 24, 6}, {FieldType::Vector6Uint32, "VECTOR6UINT32", 24, 6},
};

const TypeRow& row(FieldType t) {
  for (const TypeRow& r : kTypes)
    if (r.type == t) return r;
  throw Error("rtde: unknown field type");
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
  return s;
}

double seconds_until(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(t - std::chrono::steady_clock::now()).count();
}

}  // namespace

bool parse_field_type(const std::string& name, FieldType& type) {
  for (const TypeRow& r : kTypes)
    if (name == r.name) {
      type = r.type;
      return true;
    }
  return false;
}
std::string field_type_name(FieldType type) { return row(type).name; }
size_t field_bytes(FieldType type) { return row(type).bytes; }
int field_count(FieldType type) { return row(type).count; }

void Writer::u16(uint16_t v) {
  u8(static_cast<uint8_t>(v >> 8));
  u8(static_cast<uint8_t>(v));
}
void Writer::u32(uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) u8(static_cast<uint8_t>(v >> s));
}
void Writer::u64(uint64_t v) {
  for (int s = 56; s >= 0; s -= 8) u8(static_cast<uint8_t>(v >> s));
}
void Writer::f64(double v) {
  uint64_t u;
  std::memcpy(&u, &v, 8);
  u64(u);
}

void Reader::need(size_t n) {
  if (left() < n)
    throw Error("rtde: " + what_ + ": package too short (" + std::to_string(b_.size()) + " payload bytes)");
}
uint8_t Reader::u8() {
  need(1);
  return b_[pos_++];
}
uint16_t Reader::u16() {
  need(2);
  const uint16_t v = static_cast<uint16_t>((b_[pos_] << 8) | b_[pos_ + 1]);
  pos_ += 2;
  return v;
}
uint32_t Reader::u32() {
  need(4);
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v = (v << 8) | b_[pos_ + i];
  pos_ += 4;
  return v;
}
uint64_t Reader::u64() {
  need(8);
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | b_[pos_ + i];
  pos_ += 8;
  return v;
}
double Reader::f64() {
  const uint64_t u = u64();
  double d;
  std::memcpy(&d, &u, 8);
  return d;
}
std::string Reader::text(size_t n) {
  need(n);
  std::string s(b_.begin() + static_cast<std::ptrdiff_t>(pos_), b_.begin() + static_cast<std::ptrdiff_t>(pos_ + n));
  pos_ += n;
  return s;
}
std::string Reader::rest() { return text(left()); }

std::vector<uint8_t> encode_package(PackageType type, const std::vector<uint8_t>& payload) {
  if (payload.size() + 3 > 65535) throw Error("rtde: package of " + std::to_string(payload.size()) + " bytes is too large");
  Writer w;
  w.u16(static_cast<uint16_t>(payload.size() + 3));
  w.u8(static_cast<uint8_t>(type));
  std::vector<uint8_t> out = w.bytes();
  out.insert(out.end(), payload.begin(), payload.end());
  return out;
}

size_t Recipe::payload_bytes() const {
  size_t n = 0;
  for (FieldType t : types) n += field_bytes(t);
  return n;
}

std::vector<uint8_t> encode_data(const Recipe& recipe, const std::vector<FieldValue>& values) {
  if (values.size() != recipe.types.size())
    throw Error("rtde: " + std::to_string(values.size()) + " values for a recipe of " + std::to_string(recipe.types.size()) +
                " fields");
  Writer w;
  w.u8(recipe.id);
  for (size_t i = 0; i < values.size(); ++i) {
    const FieldType t = recipe.types[i];
    if (values[i].n != field_count(t))
      throw Error("rtde: field " + recipe.names[i] + " takes " + std::to_string(field_count(t)) + " values, got " +
                  std::to_string(values[i].n));
    for (int k = 0; k < values[i].n; ++k) {
      const double v = values[i].v[static_cast<size_t>(k)];
      switch (t) {
        case FieldType::Bool:
        case FieldType::Uint8: w.u8(static_cast<uint8_t>(v)); break;
        case FieldType::Uint32:
        case FieldType::Vector6Uint32: w.u32(static_cast<uint32_t>(v)); break;
        case FieldType::Uint64: w.u64(static_cast<uint64_t>(v)); break;
        case FieldType::Int32:
        case FieldType::Vector6Int32: w.i32(static_cast<int32_t>(v)); break;
        case FieldType::Double:
        case FieldType::Vector3d:
        case FieldType::Vector6d: w.f64(v); break;
      }
    }
  }
  return w.bytes();
}

std::vector<FieldValue> decode_data(const Recipe& recipe, Reader& r) {
  if (r.left() != recipe.payload_bytes())
    throw Error("rtde: data package of recipe " + std::to_string(recipe.id) + " has " + std::to_string(r.left()) +
                " bytes, the recipe " + std::to_string(recipe.payload_bytes()));
  std::vector<FieldValue> out(recipe.types.size());
  for (size_t i = 0; i < recipe.types.size(); ++i) {
    const FieldType t = recipe.types[i];
    FieldValue& f = out[i];
    f.n = field_count(t);
    for (int k = 0; k < f.n; ++k) {
      double& v = f.v[static_cast<size_t>(k)];
      switch (t) {
        case FieldType::Bool:
        case FieldType::Uint8: v = r.u8(); break;
        case FieldType::Uint32:
        case FieldType::Vector6Uint32: v = r.u32(); break;
        case FieldType::Uint64: v = static_cast<double>(r.u64()); break;
        case FieldType::Int32:
        case FieldType::Vector6Int32: v = r.i32(); break;
        case FieldType::Double:
        case FieldType::Vector3d:
        case FieldType::Vector6d: v = r.f64(); break;
      }
    }
  }
  return out;
}

std::string ControllerVersion::text() const {
  return std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(bugfix) + "." + std::to_string(build);
}

// ---- the client ----------------------------------------------------------------------------------

std::string Client::where() const { return "RTDE at " + opt_.host + ":" + std::to_string(opt_.port); }

Client::Client(const ClientOptions& options) : opt_(options) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const int rc = getaddrinfo(opt_.host.c_str(), std::to_string(opt_.port).c_str(), &hints, &res);
  if (rc != 0) throw Error(where() + ": cannot resolve the host (" + gai_strerror(rc) + ")");
  std::string last = "no address";
  for (addrinfo* a = res; a && fd_ < 0; a = a->ai_next) {
    const int fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    int r = connect(fd, a->ai_addr, a->ai_addrlen);
    if (r < 0 && errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      r = poll(&p, 1, static_cast<int>(opt_.timeout_s * 1000));
      if (r == 0) {
        last = "no answer within " + std::to_string(opt_.timeout_s) + " s";
        ::close(fd);
        continue;
      }
      int err = 0;
      socklen_t len = sizeof err;
      getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
      r = err ? -1 : 0;
      errno = err;
    }
    if (r < 0) {
      last = std::strerror(errno);
      ::close(fd);
      continue;
    }
    fd_ = fd;
  }
  freeaddrinfo(res);
  if (fd_ < 0) throw Error(where() + ": cannot connect (" + last + ")");
  const int one = 1;
  setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  connected_ = true;

  Writer v;
  v.u16(kProtocolVersion);
  std::vector<uint8_t> reply = request(PackageType::RequestProtocolVersion, v.bytes(), "protocol version request");
  Reader rv(reply, "protocol version reply");
  if (rv.u8() != 1) {
    close();
    throw Error(where() + ": the controller does not accept RTDE protocol version " + std::to_string(kProtocolVersion) +
                " (ipress targets e-Series controllers with PolyScope 5.x)");
  }
  reply = request(PackageType::GetUrcontrolVersion, {}, "controller version request");
  Reader rc2(reply, "controller version reply");
  version_.major = rc2.u32();
  version_.minor = rc2.u32();
  version_.bugfix = rc2.u32();
  version_.build = rc2.u32();
}

Client::~Client() { close(); }

void Client::close() {
  stop_ = true;
  if (fd_ >= 0) shutdown(fd_, SHUT_RDWR);
  if (reader_.joinable()) reader_.join();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  connected_ = false;
}

void Client::fail(const std::string& why) {
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    if (error_.empty()) error_ = where() + ": " + why;
  }
  connected_ = false;
  reply_cv_.notify_all();
}

std::string Client::error() const {
  std::lock_guard<std::mutex> lock(state_mutex_);
  return error_;
}

void Client::send_package(PackageType type, const std::vector<uint8_t>& payload) {
  const std::vector<uint8_t> bytes = encode_package(type, payload);
  std::lock_guard<std::mutex> lock(send_mutex_);
  size_t off = 0;
  while (off < bytes.size()) {
    const ssize_t n = ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      pollfd p{fd_, POLLOUT, 0};
      if (poll(&p, 1, static_cast<int>(opt_.timeout_s * 1000)) <= 0) throw Error(where() + ": send timed out");
      continue;
    }
    if (n <= 0) throw Error(where() + ": connection lost while sending (" + std::strerror(errno) + ")");
    off += static_cast<size_t>(n);
  }
}

// One whole package from the socket (false: nothing within timeout_s). ipress::Error on a closed
// connection or a size field below the header's.
bool Client::read_package(PackageType& type, std::vector<uint8_t>& payload, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(timeout_s));
  for (;;) {
    if (inbuf_.size() >= 3) {
      const size_t size = (static_cast<size_t>(inbuf_[0]) << 8) | inbuf_[1];
      if (size < 3) throw Error(where() + ": malformed package (size field " + std::to_string(size) + ")");
      if (inbuf_.size() >= size) {
        type = static_cast<PackageType>(inbuf_[2]);
        payload.assign(inbuf_.begin() + 3, inbuf_.begin() + static_cast<std::ptrdiff_t>(size));
        inbuf_.erase(inbuf_.begin(), inbuf_.begin() + static_cast<std::ptrdiff_t>(size));
        return true;
      }
    }
    const double left = seconds_until(deadline);
    if (left <= 0 || stop_) return false;
    pollfd p{fd_, POLLIN, 0};
    const int r = poll(&p, 1, std::max(1, static_cast<int>(std::min(left, 0.05) * 1000)));
    if (r < 0 && errno != EINTR) throw Error(where() + ": poll failed (" + std::strerror(errno) + ")");
    if (r <= 0) continue;
    uint8_t buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n == 0) throw Error(where() + ": the controller closed the connection");
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      throw Error(where() + ": connection lost (" + std::strerror(errno) + ")");
    }
    inbuf_.insert(inbuf_.end(), buf, buf + n);
  }
}

// Sends a control package and waits for the reply of the same type (text messages in between
// are kept). Only before streaming starts: afterwards the reader thread owns the socket.
std::vector<uint8_t> Client::request(PackageType type, const std::vector<uint8_t>& payload, const std::string& step) {
  try {
    send_package(type, payload);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                                  std::chrono::duration<double>(opt_.timeout_s));
    for (;;) {
      PackageType got;
      std::vector<uint8_t> reply;
      if (!read_package(got, reply, std::max(0.0, seconds_until(deadline))))
        throw Error(where() + ": no reply to the " + step + " within " + std::to_string(opt_.timeout_s) + " s");
      if (got == type) return reply;
      if (got == PackageType::TextMessage) {
        Reader r(reply, "text message");
        TextMessage m;
        m.message = r.text(r.u8());
        m.source = r.text(r.u8());
        m.level = r.u8();
        std::lock_guard<std::mutex> lock(state_mutex_);
        messages_.push_back(m);
      }
      // anything else before streaming (a stray data package) is skipped
    }
  } catch (const Error&) {
    connected_ = false;
    throw;
  }
}

const Recipe& Client::setup_outputs(const std::vector<std::string>& names, double frequency_hz) {
  return setup_outputs_with_fallback(names, frequency_hz, {});
}

const Recipe& Client::setup_outputs_with_fallback(std::vector<std::string> names, double frequency_hz,
                                                  const std::vector<std::pair<std::string, std::string>>& fallbacks) {
  if (!(frequency_hz > 0 && frequency_hz <= 500))
    throw Error(where() + ": output frequency must be in (0, 500] Hz, got " + std::to_string(frequency_hz));
  for (int attempt = 0; attempt < 2; ++attempt) {
    Writer w;
    w.f64(frequency_hz);
    w.text(join(names));
    const std::vector<uint8_t> reply = request(PackageType::SetupOutputs, w.bytes(), "output recipe setup");
    Reader r(reply, "output setup reply");
    Recipe rec;
    rec.id = r.u8();
    const std::vector<std::string> types = split(r.rest(), ',');
    if (types.size() != names.size())
      throw Error(where() + ": output setup answered " + std::to_string(types.size()) + " types for " +
                  std::to_string(names.size()) + " variables");
    std::vector<std::string> missing;
    bool replaced = false;
    for (size_t i = 0; i < types.size(); ++i) {
      FieldType t;
      if (parse_field_type(types[i], t)) {
        rec.types.push_back(t);
        continue;
      }
      missing.push_back(names[i] + " (" + types[i] + ")");
      for (const auto& [from, to] : fallbacks)
        if (attempt == 0 && names[i] == from) {
          names[i] = to;
          replaced = true;
        }
    }
    if (missing.empty()) {
      rec.names = names;
      outputs_ = rec;
      return outputs_;
    }
    if (!replaced || attempt == 1)
      throw Error(where() + ": the controller " + version_.text() + " does not offer the output variable(s) " + join(missing));
  }
  throw Error(where() + ": output setup failed");
}

const Recipe& Client::setup_inputs(const std::vector<std::string>& names) {
  Writer w;
  w.text(join(names));
  const std::vector<uint8_t> reply = request(PackageType::SetupInputs, w.bytes(), "input recipe setup");
  Reader r(reply, "input setup reply");
  Recipe rec;
  rec.id = r.u8();
  const std::vector<std::string> types = split(r.rest(), ',');
  if (types.size() != names.size())
    throw Error(where() + ": input setup answered " + std::to_string(types.size()) + " types for " +
                std::to_string(names.size()) + " variables");
  std::vector<std::string> bad;
  for (size_t i = 0; i < types.size(); ++i) {
    FieldType t;
    if (parse_field_type(types[i], t)) rec.types.push_back(t);
    else bad.push_back(names[i] + " (" + types[i] + (types[i] == "IN_USE" ? ": another RTDE client writes it" : "") + ")");
  }
  if (!bad.empty()) throw Error(where() + ": cannot write the input variable(s) " + join(bad));
  if (rec.id == 0) throw Error(where() + ": input setup returned recipe id 0");
  rec.names = names;
  inputs_ = rec;
  return inputs_;
}

void Client::start(DataCallback on_data) {
  if (outputs_.names.empty()) throw Error(where() + ": start before the output recipe was set up");
  const std::vector<uint8_t> reply = request(PackageType::Start, {}, "start request");
  Reader r(reply, "start reply");
  if (r.u8() != 1) throw Error(where() + ": the controller refused to start streaming");
  streaming_ = true;
  reader_ = std::thread([this, on_data = std::move(on_data)] { reader_loop(on_data); });
}

void Client::reader_loop(DataCallback on_data) {
  try {
    while (!stop_) {
      PackageType type;
      std::vector<uint8_t> payload;
      if (!read_package(type, payload, opt_.timeout_s)) {
        if (stop_) break;
        fail("no data for " + std::to_string(opt_.timeout_s) + " s");
        return;
      }
      const auto received = std::chrono::steady_clock::now();
      if (type == PackageType::DataPackage) {
        Reader r(payload, "data package");
        const uint8_t id = r.u8();
        if (id != outputs_.id) throw Error("data package of unknown recipe " + std::to_string(id));
        const std::vector<FieldValue> values = decode_data(outputs_, r);
        ++data_packages_;
        if (on_data) on_data(received, values);
      } else if (type == PackageType::TextMessage) {
        Reader r(payload, "text message");
        TextMessage m;
        m.message = r.text(r.u8());
        m.source = r.text(r.u8());
        m.level = r.u8();
        std::lock_guard<std::mutex> lock(state_mutex_);
        messages_.push_back(m);
      } else if (type == PackageType::Pause) {
        Reader r(payload, "pause reply");
        std::lock_guard<std::mutex> lock(state_mutex_);
        pause_reply_ = r.u8() == 1 ? 1 : 0;
        reply_cv_.notify_all();
      }
    }
  } catch (const std::exception& e) {
    fail(e.what());
  }
}

bool Client::pause() {
  if (!connected_) return false;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    pause_reply_ = -1;
  }
  try {
    send_package(PackageType::Pause, {});
  } catch (const Error& e) {
    fail(e.what());
    return false;
  }
  std::unique_lock<std::mutex> lock(state_mutex_);
  reply_cv_.wait_for(lock, std::chrono::duration<double>(opt_.timeout_s),
                     [&] { return pause_reply_ >= 0 || !connected_.load(); });
  if (pause_reply_ == 1) streaming_ = false;
  return pause_reply_ == 1;
}

bool Client::send_inputs(const std::vector<FieldValue>& values) {
  if (!connected_ || inputs_.names.empty()) return false;
  try {
    send_package(PackageType::DataPackage, encode_data(inputs_, values));
    return true;
  } catch (const Error& e) {
    fail(e.what());
    return false;
  }
}

bool Client::send_message(const std::string& message, const std::string& source, int level) {
  if (!connected_) return false;
  Writer w;
  w.u8(static_cast<uint8_t>(std::min<size_t>(message.size(), 255)));
  w.text(message.substr(0, 255));
  w.u8(static_cast<uint8_t>(std::min<size_t>(source.size(), 255)));
  w.text(source.substr(0, 255));
  w.u8(static_cast<uint8_t>(level));
  try {
    send_package(PackageType::TextMessage, w.bytes());
    return true;
  } catch (const Error& e) {
    fail(e.what());
    return false;
  }
}

std::vector<TextMessage> Client::take_messages() {
  std::lock_guard<std::mutex> lock(state_mutex_);
  std::vector<TextMessage> out;
  out.swap(messages_);
  return out;
}

}  // namespace ipress::real::rtde
