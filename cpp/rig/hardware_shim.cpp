#include "phrod/rig/hardware_shim.hpp"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <thread>

#include "phrod/core/validation.hpp"

namespace phrod {

namespace {
double steady_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

SteadyClock::SteadyClock() : origin_(steady_seconds()) {}

double SteadyClock::now() { return steady_seconds() - origin_; }

void SteadyClock::sleep_until(double time) {
  // Sleep for the bulk, then spin the last 200 µs: a plain sleep overshoots by ~50-100 µs.
  const double coarse = time - now() - 200e-6;
  if (coarse > 0) std::this_thread::sleep_for(std::chrono::duration<double>(coarse));
  while (now() < time) {
  }
}

SampleLog::SampleLog(const std::string& path, int flush_every) : flush_every_(flush_every) {
  require_count("SampleLog flush_every", flush_every, 1, 100000000);
  file_ = std::fopen(path.c_str(), "w");
  if (!file_) {
    throw std::runtime_error("SampleLog: cannot open '" + path +
                             "' for writing: " + std::strerror(errno));
  }
  std::fprintf(file_, "%s\n", kHeader);
  std::fflush(file_);
}

SampleLog::~SampleLog() {
  if (file_) std::fclose(file_);
}

void SampleLog::append(const LogRecord& r) {
  // %.17g round-trips doubles; stdio's buffer means no allocation here.
  std::fprintf(file_, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%u\n", r.time, r.tip, r.actuator,
               r.target, r.voltage, r.command, r.lateness, r.status);
  if (++records_ % flush_every_ == 0) std::fflush(file_);
}

void SampleLog::flush() { std::fflush(file_); }

std::vector<LogRecord> SampleLog::read(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "r");
  if (!file) {
    throw std::runtime_error("SampleLog: cannot open '" + path + "': " + std::strerror(errno));
  }
  std::vector<LogRecord> records;
  char line[512];
  bool header = true;
  while (std::fgets(line, sizeof(line), file)) {
    const size_t length = std::strlen(line);
    if (length == 0 || line[length - 1] != '\n') break;  // a truncated last line
    if (header) {
      header = false;
      if (std::strncmp(line, kHeader, std::strlen(kHeader)) != 0) {
        std::fclose(file);
        throw std::runtime_error("SampleLog: '" + path + "' is not a phrod sample log");
      }
      continue;
    }
    LogRecord r{};
    unsigned status = 0;
    const int fields =
        std::sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%u", &r.time, &r.tip, &r.actuator, &r.target,
                    &r.voltage, &r.command, &r.lateness, &status);
    if (fields != 8) break;  // a torn record: everything before it is valid
    r.status = status;
    records.push_back(r);
  }
  std::fclose(file);
  return records;
}

ControlLoop::ControlLoop(EmbeddedController& controller, PositionSensor& tip,
                         PositionSensor& actuator, VoltageOutput& output, Clock& clock)
    : controller_(controller), tip_(tip), actuator_(actuator), output_(output), clock_(clock) {}

LoopStatistics ControlLoop::run(double duration, const TargetSchedule& schedule, SampleLog* log,
                                const volatile bool* stop) {
  require_positive("duration", duration, "s");
  const double period = controller_.config().sample_period;
  const long ticks = static_cast<long>(std::floor(duration / period + 1e-9));
  LoopStatistics statistics;
  const double start = clock_.now();
  double lateness_sum = 0.0;
  for (long k = 0; k < ticks; ++k) {
    if (stop && *stop) break;
    const double due = start + k * period;
    clock_.sleep_until(due);
    const double began = clock_.now();
    const double lateness = began - due;
    const double time = due - start;
    const SensorReading tip = tip_.read();
    const SensorReading actuator = actuator_.read();
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double target = schedule.target(time);
    if (target != controller_.target()) controller_.set_target(target);
    const EmbeddedOutput out = controller_.step(
        PositionSample{tip.valid ? tip.position : nan, tip.sequence},
        PositionSample{actuator.valid ? actuator.position : nan, actuator.sequence});
    output_.write(out.command);
    if (log) {
      log->append(LogRecord{time, tip.position, actuator.position, target, out.voltage, out.command,
                            lateness, out.status});
    }
    ++statistics.ticks;
    statistics.status_union |= out.status;
    statistics.max_lateness = std::fmax(statistics.max_lateness, lateness);
    lateness_sum += lateness;
    if (clock_.now() > due + period) ++statistics.overruns;
  }
  output_.write(controller_.config().safe_voltage / controller_.config().amplifier_gain);
  if (log) log->flush();
  statistics.mean_lateness = statistics.ticks ? lateness_sum / statistics.ticks : 0.0;
  return statistics;
}

}  // namespace phrod
