#pragma once
// A client of Universal Robots' Real-Time Data Exchange (RTDE, TCP port 30004), written from UR's
// public RTDE guide, protocol version 2 (e-Series controllers with PolyScope 5.x; CB3 controllers
// from 3.4 speak version 2 too, but this code is only meant for e-Series).
//
// Wire format: every package is uint16 size (header included) + uint8 type + payload, numbers
// big-endian, doubles IEEE 754, strings without terminator (their length follows from the size).
//   'V' request protocol version: uint16 version   -> uint8 accepted
//   'v' get URControl version:    -                -> uint32 major, minor, bugfix, build
//   'O' setup outputs:            double frequency, "name,name,..."  -> uint8 recipe id, "TYPE,TYPE,..."
//   'I' setup inputs:             "name,name,..."  -> uint8 recipe id, "TYPE,TYPE,..."
//   'S' start / 'P' pause:        -                -> uint8 accepted
//   'U' data package:             uint8 recipe id, the recipe's fields in order (both directions)
//   'M' text message:             uint8 n, message, uint8 n, source, uint8 warning level
// A type NOT_FOUND (or IN_USE for an input another client holds) names a variable the controller
// does not offer; the setup then fails with a message naming it (or, for outputs, the caller's
// fallback is tried: Client::setup_outputs_with_fallback).
//
// Threads: the constructor performs the handshake; start() begins streaming and a reader thread
// that calls the data callback for every output package (at the recipe's frequency, up to 500 Hz).
// send_inputs() may be called from any thread. A dropped connection, a malformed package or a
// silence longer than the timeout ends the reader: connected() turns false and error() says why.
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ipress::real::rtde {

constexpr uint16_t kProtocolVersion = 2;
constexpr int kDefaultPort = 30004;

enum class PackageType : uint8_t {
  RequestProtocolVersion = 'V',
  GetUrcontrolVersion = 'v',
  TextMessage = 'M',
  DataPackage = 'U',
  SetupOutputs = 'O',
  SetupInputs = 'I',
  Start = 'S',
  Pause = 'P',
};

enum class FieldType { Bool, Uint8, Uint32, Uint64, Int32, Double, Vector3d, Vector6d, Vector6Int32, Vector6Uint32 };

/// "DOUBLE" -> FieldType::Double, ...; false for an unknown name (NOT_FOUND, IN_USE, ...).
bool parse_field_type(const std::string& name, FieldType& type);
std::string field_type_name(FieldType type);
/// Bytes of one field on the wire, and its number of values (1, 3 or 6).
size_t field_bytes(FieldType type);
int field_count(FieldType type);

/// Big-endian writing and reading of package payloads. Reader throws ipress::Error naming `what`
/// when the payload is shorter than asked.
class Writer {
 public:
  void u8(uint8_t v) { bytes_.push_back(v); }
  void u16(uint16_t v);
  void u32(uint32_t v);
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void u64(uint64_t v);
  void f64(double v);
  void text(const std::string& s) { bytes_.insert(bytes_.end(), s.begin(), s.end()); }
  const std::vector<uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};

class Reader {
 public:
  Reader(const std::vector<uint8_t>& bytes, std::string what) : b_(bytes), what_(std::move(what)) {}
  uint8_t u8();
  uint16_t u16();
  uint32_t u32();
  int32_t i32() { return static_cast<int32_t>(u32()); }
  uint64_t u64();
  double f64();
  std::string rest();
  std::string text(size_t n);
  size_t left() const { return b_.size() - pos_; }

 private:
  void need(size_t n);
  const std::vector<uint8_t>& b_;
  std::string what_;
  size_t pos_ = 0;
};

/// A whole package on the wire: size + type + payload (ipress::Error if it exceeds 65535 bytes).
std::vector<uint8_t> encode_package(PackageType type, const std::vector<uint8_t>& payload);

/// One field's values (n = 1, 3 or 6; integers and booleans exactly representable as doubles).
struct FieldValue {
  std::array<double, 6> v{};
  int n = 1;
  double scalar() const { return v[0]; }
};

struct Recipe {
  uint8_t id = 0;
  std::vector<std::string> names;
  std::vector<FieldType> types;
  size_t payload_bytes() const;  // recipe id excluded
};

/// Encodes a data package's payload (recipe id first); ipress::Error if values do not match.
std::vector<uint8_t> encode_data(const Recipe& recipe, const std::vector<FieldValue>& values);
/// Decodes a data package's payload after its recipe id; ipress::Error if the size is not the recipe's.
std::vector<FieldValue> decode_data(const Recipe& recipe, Reader& payload);

struct ControllerVersion {
  uint32_t major = 0, minor = 0, bugfix = 0, build = 0;
  std::string text() const;  // "5.11.1.108318"
};

struct TextMessage {
  std::string message, source;
  int level = 0;  // 0 exception, 1 error, 2 warning, 3 info (the guide's warning levels)
};

struct ClientOptions {
  std::string host = "127.0.0.1";
  int port = kDefaultPort;
  double timeout_s = 2.0;  // connect, each handshake reply, and silence while streaming
};

/// Called on the reader thread for each output data package, with its host receive time.
using DataCallback = std::function<void(std::chrono::steady_clock::time_point received, const std::vector<FieldValue>&)>;

class Client {
 public:
  /// Connects and negotiates protocol version 2, then reads the controller version. ipress::Error
  /// naming host:port and the step that failed (refused, timeout, version not accepted).
  explicit Client(const ClientOptions& options);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  const ControllerVersion& controller_version() const { return version_; }
  /// Output recipe at frequency_hz; ipress::Error naming every variable the controller lacks.
  const Recipe& setup_outputs(const std::vector<std::string>& names, double frequency_hz);
  /// As setup_outputs, but a variable the controller lacks is replaced by its entry in
  /// fallbacks (name -> alternative), e.g. safety_status -> safety_mode on older controllers.
  const Recipe& setup_outputs_with_fallback(std::vector<std::string> names, double frequency_hz,
                                            const std::vector<std::pair<std::string, std::string>>& fallbacks);
  const Recipe& setup_inputs(const std::vector<std::string>& names);
  const Recipe& output_recipe() const { return outputs_; }
  const Recipe& input_recipe() const { return inputs_; }

  /// Starts streaming (ipress::Error if refused) and the reader thread calling on_data.
  void start(DataCallback on_data);
  /// Asks the controller to pause streaming and waits for its answer (false: none or refused).
  bool pause();
  /// Sends one input data package (every input field, in recipe order). False if disconnected.
  bool send_inputs(const std::vector<FieldValue>& values);
  /// Sends a text message to the controller's log.
  bool send_message(const std::string& message, const std::string& source, int level = 3);

  bool connected() const { return connected_.load(); }
  std::string error() const;
  /// Text messages the controller sent since the last call.
  std::vector<TextMessage> take_messages();
  /// Packages seen by the reader thread, by type (data packages, messages, others).
  int64_t data_packages() const { return data_packages_.load(); }
  /// Closes the connection (the destructor does too).
  void close();

 private:
  void send_package(PackageType type, const std::vector<uint8_t>& payload);
  bool read_package(PackageType& type, std::vector<uint8_t>& payload, double timeout_s);
  std::vector<uint8_t> request(PackageType type, const std::vector<uint8_t>& payload, const std::string& step);
  void reader_loop(DataCallback on_data);
  void fail(const std::string& why);
  std::string where() const;

  ClientOptions opt_;
  int fd_ = -1;
  std::vector<uint8_t> inbuf_;
  ControllerVersion version_;
  Recipe outputs_, inputs_;
  std::mutex send_mutex_;
  mutable std::mutex state_mutex_;
  std::condition_variable reply_cv_;
  std::string error_;
  std::vector<TextMessage> messages_;
  int pause_reply_ = -1;  // -1 none yet, 0 refused, 1 accepted (set by the reader thread)
  std::atomic<bool> connected_{false}, stop_{false}, streaming_{false};
  std::atomic<int64_t> data_packages_{0};
  std::thread reader_;
};

}  // namespace ipress::real::rtde
