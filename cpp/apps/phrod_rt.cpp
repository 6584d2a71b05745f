// phrod-rt: the embedded controller of both lateral axes at a fixed rate on a Linux PC (issue 19),
// with any of its laws (eq. (61), collocated, observer), over the simulated plant in-process or a
// plant process on POSIX shared memory. The loop is
// phrod::rt::run_realtime (include/phrod/rt/realtime_runner.hpp); this file is its command
// line: the flags, the real-time setup, the signals, the summary.
//
//   phrod-rt --plant simulated --rate-hz 10000 --duration 1 --setpoint-um 4 0 --json
//
// Exit codes: 0 the run completed; 1 it ended on a fault (a plant peer that stopped beating, a
// failed log, a latched controller fault) or could not start; 2 a bad configuration (the flag,
// its value and the valid range on stderr); 130 stopped by SIGINT or SIGTERM (the actuator at
// 0 V, the log complete, the summary printed).
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef PHROD_HAVE_IIO
#include "phrod/rt/iio_plant_io.hpp"
#endif
#include "phrod/rt/monotonic_clock.hpp"
#include "phrod/rt/observer_law.hpp"
#include "phrod/rt/period_log.hpp"
#include "phrod/rt/realtime_runner.hpp"
#include "phrod/rt/realtime_scheduling.hpp"
#include "phrod/rt/shm_channel.hpp"
#include "phrod/rt/simulated_plant_io.hpp"
#include "phrod/rt/simulated_plant_peer.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;  // the signal that asked to stop (0: none)

extern "C" void on_signal(int number) { g_stop = number; }

constexpr const char* kUsage =
    "usage: phrod-rt [--plant simulated|shm|iio] [--rate-hz R] [--duration S] [--setpoint-um X Y]\n"
    "                [--gains KT BT] [--law ida-pbc|collocated|observer] [--modal-gain G]\n"
    "                [--observer-elements N] [--elements N] [--log FILE]\n"
    "                [--shm-name NAME] [--peer-timeout-periods N] [--peer-wait S]\n"
    "                [--max-stale-periods N] [--iio-config FILE]\n"
    "                [--priority P] [--no-realtime] [--json]\n"
    "       phrod-rt --serve-plant [--shm-name NAME] [--elements N] [--peer-wait S]\n"
    "                [--priority P] [--no-realtime] [--json]\n";

constexpr const char* kHelp =
    "Runs phrod's embedded controller (both lateral axes; eq. (61), its collocated variant, or\n"
    "the collocated law with the observer's damping of the first bending mode) at a fixed rate on "
    "an absolute CLOCK_MONOTONIC timeline (clock_nanosleep TIMER_ABSTIME), with\n"
    "SCHED_FIFO and mlockall when the system permits them (a warning when not).\n\n"
    "  --plant simulated|shm|iio  the fibre on the tube simulated in-process (default), a plant\n"
    "                          process on POSIX shared memory (--shm-name), or a DAQ through\n"
    "                          libiio (--iio-config; only when built with libiio)\n"
    "  --rate-hz R             control rate, 1..100000 Hz (default 10000)\n"
    "  --duration S            run time, (0, 1e6] s (default 1)\n"
    "  --setpoint-um X Y       p* of x and y, µm (default 4 0: the thesis's 4 µm step)\n"
    "  --gains KT BT           Kt (N/m) and bt (N s/m) of eq. (61) (default: the law's, ida-pbc\n"
    "                          1 0.1, collocated and observer 50 1)\n"
    "  --law ida-pbc|collocated|observer  the control law (default ida-pbc); observer: the\n"
    "                          collocated law plus the first mode's damping from a Kalman\n"
    "                          observer on the fibre's reduced model (derived at start-up)\n"
    "  --modal-gain G          the observer law's modal gain g, >= 0 1/s (default 50)\n"
    "  --observer-elements N   rod elements of the fibre the observer's model is reduced from,\n"
    "                          1..200 (default 20)\n"
    "  --elements N            rod elements of the simulated plant, 1..100 (default 10)\n"
    "  --log FILE              every period's samples, outputs and timing (CSV; grows in\n"
    "                          FILE.partial, renamed to FILE when the run ends; removed if the\n"
    "                          log fails)\n"
    "  --shm-name NAME         the shared-memory segment (default /phrod-rt)\n"
    "  --iio-config FILE       --plant iio: the libiio context and the six channels (tip_x,\n"
    "                          tip_y, tube_x, tube_y inputs; drive_x, drive_y outputs) with\n"
    "                          their conversions, `key = value` lines (docs/model.md)\n"
    "  --peer-timeout-periods N  a peer whose heartbeat stops for N periods is dead: the\n"
    "                          runner goes safe (0 V) and exits 1 (1..1000000, default 20)\n"
    "  --max-stale-periods N   periods without a new sample before the controller's stale-sensor\n"
    "                          fault (1..1000000, default 10)\n"
    "  --peer-wait S           how long to wait for the peer's first beat, (0, 3600] s\n"
    "                          (default 5)\n"
    "  --priority P            SCHED_FIFO priority, 1..99 (default 80)\n"
    "  --no-realtime           ask for neither SCHED_FIFO nor mlockall\n"
    "  --serve-plant           be the plant instead: the simulated plant as the peer process of\n"
    "                          a phrod-rt --plant shm on --shm-name (its rate from the segment;\n"
    "                          --peer-wait: how long to wait for the segment); ends when the\n"
    "                          runner stops (exit 0) or stops beating for 1 s (exit 1)\n"
    "  --json                  print one JSON object (latency_p50_us, latency_p99_us,\n"
    "                          latency_p999_us, latency_max_us, overruns, final_error_um, ...)\n";

struct Arguments {
  std::string plant = "simulated";
  double rate_hz = 10000.0;
  double duration = 1.0;
  double setpoint_um[2] = {4.0, 0.0};
  double gains[2] = {1.0, 0.1};
  bool gains_given = false;
  std::string law = "ida-pbc";
  double modal_gain = 50.0;
  bool modal_gain_given = false;
  int observer_elements = 20;
  bool observer_elements_given = false;
  int elements = 10;
  std::string log_path;
  std::string shm_name = "/phrod-rt";
  std::string iio_config;
  int peer_timeout_periods = 20;
  int max_stale_periods = 10;
  double peer_wait = 5.0;
  int priority = 80;
  bool realtime = true;
  bool json = false;
  bool serve_plant = false;
};

struct UsageError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

double number(const char* flag, const char* text) {
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(text, &end);
  if (end == text || *end != '\0') {
    throw UsageError(std::string(flag) + " = '" + text + "' is not a number");
  }
  return value;
}

int integer(const char* flag, const char* text, long low, long high) {
  char* end = nullptr;
  errno = 0;
  const long value = std::strtol(text, &end, 10);
  if (end == text || *end != '\0' || errno == ERANGE || value < low || value > high) {
    throw UsageError(std::string(flag) + " = '" + text + "' is invalid: it must be an integer in " +
                     std::to_string(low) + ".." + std::to_string(high));
  }
  return static_cast<int>(value);
}

Arguments parse(int argc, char** argv) {
  Arguments args;
  std::vector<std::string> seen;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    const auto values = [&](int count) {
      if (i + count >= argc) {
        throw UsageError(flag + " needs " + std::to_string(count) +
                         (count == 1 ? " value" : " values"));
      }
      const int first = i + 1;
      i += count;
      return first;
    };
    if (flag == "--help" || flag == "-h") {
      std::printf("%s\n%s", kUsage, kHelp);
      std::exit(0);
    }
    for (const std::string& earlier : seen) {
      if (earlier == flag) throw UsageError(flag + " is given twice");
    }
    seen.push_back(flag);
    if (flag == "--plant") {
      args.plant = argv[values(1)];
      if (args.plant != "simulated" && args.plant != "shm" && args.plant != "iio") {
        throw UsageError("--plant = '" + args.plant + "' is invalid: use simulated, shm or iio");
      }
    } else if (flag == "--rate-hz") {
      args.rate_hz = number("--rate-hz", argv[values(1)]);
    } else if (flag == "--duration") {
      args.duration = number("--duration", argv[values(1)]);
    } else if (flag == "--setpoint-um") {
      const int k = values(2);
      args.setpoint_um[0] = number("--setpoint-um", argv[k]);
      args.setpoint_um[1] = number("--setpoint-um", argv[k + 1]);
    } else if (flag == "--gains") {
      const int k = values(2);
      args.gains[0] = number("--gains", argv[k]);
      args.gains[1] = number("--gains", argv[k + 1]);
      args.gains_given = true;
    } else if (flag == "--law") {
      args.law = argv[values(1)];
      if (args.law != "ida-pbc" && args.law != "collocated" && args.law != "observer") {
        throw UsageError("--law = '" + args.law +
                         "' is invalid: use ida-pbc, collocated or observer");
      }
    } else if (flag == "--modal-gain") {
      args.modal_gain = number("--modal-gain", argv[values(1)]);
      args.modal_gain_given = true;
    } else if (flag == "--observer-elements") {
      args.observer_elements = integer("--observer-elements", argv[values(1)], 1, 200);
      args.observer_elements_given = true;
    } else if (flag == "--elements") {
      args.elements = integer("--elements", argv[values(1)], 1, 100);
    } else if (flag == "--log") {
      args.log_path = argv[values(1)];
      if (args.log_path.empty()) throw UsageError("--log = '' is invalid: give a file name");
    } else if (flag == "--iio-config") {
      args.iio_config = argv[values(1)];
      if (args.iio_config.empty()) throw UsageError("--iio-config = '' is invalid: give a file");
    } else if (flag == "--shm-name") {
      args.shm_name = argv[values(1)];
    } else if (flag == "--peer-timeout-periods") {
      args.peer_timeout_periods = integer("--peer-timeout-periods", argv[values(1)], 1, 1000000);
    } else if (flag == "--max-stale-periods") {
      args.max_stale_periods = integer("--max-stale-periods", argv[values(1)], 1, 1000000);
    } else if (flag == "--peer-wait") {
      args.peer_wait = number("--peer-wait", argv[values(1)]);
      if (!(args.peer_wait > 0.0 && args.peer_wait <= 3600.0)) {
        throw UsageError("--peer-wait = " + std::string(argv[i]) +
                         " s is invalid: it must lie in (0, 3600] s");
      }
    } else if (flag == "--priority") {
      args.priority = integer("--priority", argv[values(1)], 1, 99);
    } else if (flag == "--no-realtime") {
      args.realtime = false;
    } else if (flag == "--json") {
      args.json = true;
    } else if (flag == "--serve-plant") {
      args.serve_plant = true;
    } else {
      throw UsageError("unknown option '" + flag + "' (phrod-rt --help lists them)");
    }
  }
  if (args.plant == "iio" && args.iio_config.empty()) {
    throw UsageError("--plant iio needs --iio-config FILE (the context and its six channels)");
  }
  if (args.plant != "iio" && !args.iio_config.empty()) {
    throw UsageError("--iio-config is only for --plant iio (the plant is " + args.plant + ")");
  }
  if (args.law != "observer" && (args.modal_gain_given || args.observer_elements_given)) {
    throw UsageError(std::string(args.modal_gain_given ? "--modal-gain" : "--observer-elements") +
                     " is only for --law observer (the law is " + args.law + ")");
  }
  // The law's default gains, as phrod's Python registry (phrod.controllers): eq. (61) is stable
  // on this plant at 1 0.1; the collocated laws are passive at 50 1.
  if (!args.gains_given && args.law != "ida-pbc") {
    args.gains[0] = 50.0;
    args.gains[1] = 1.0;
  }
  return args;
}

// A double for JSON: finite as %.17g, otherwise null.
std::string json_number(double value) {
  if (!std::isfinite(value)) return "null";
  char text[40];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

std::string json_string(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char escaped[8];
      std::snprintf(escaped, sizeof(escaped), "\\u%04x", static_cast<unsigned>(c));
      out += escaped;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

const char* signal_name(int number) {
  if (number == SIGINT) return "SIGINT";
  if (number == SIGTERM) return "SIGTERM";
  return "signal";
}

void install_signal_handlers() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

// SCHED_FIFO and mlockall as the flags ask; a refusal is a warning on stderr, not an error.
phrod::rt::RealtimeState enter_realtime_or_warn(const Arguments& args) {
  phrod::rt::RealtimeRequest request;
  request.lock_memory = request.fifo = args.realtime;
  request.priority = args.priority;
  phrod::rt::RealtimeState realtime = phrod::rt::enter_realtime(request);
  if (!realtime.warning.empty()) std::fputs(realtime.warning.c_str(), stderr);
  return realtime;
}

// phrod-rt --serve-plant: the simulated plant as the shared-memory peer.
int serve(const Arguments& args) {
  using namespace phrod::rt;
  SimulatedPlantOptions plant;
  plant.elements = args.elements;
  install_signal_handlers();
  // The plant process is a real-time process too: it must answer within a period.
  const phrod::rt::RealtimeState realtime = enter_realtime_or_warn(args);
  const PeerResult result =
      serve_simulated_plant(args.shm_name, plant, args.peer_wait, 1.0, &g_stop);
  if (args.json) {
    std::printf("{\"served_ticks\": %lld, \"ended\": %s, \"runner_lost\": %s}\n",
                static_cast<long long>(result.ticks), json_string(result.ended).c_str(),
                result.runner_lost ? "true" : "false");
  } else {
    std::printf("phrod-rt --serve-plant: served %lld ticks; %s\n",
                static_cast<long long>(result.ticks), result.ended.c_str());
  }
  std::fflush(stdout);
  if (g_stop) return 130;
  return result.runner_lost ? 1 : 0;
}

int run(const Arguments& args) {
  using namespace phrod::rt;
  if (args.serve_plant) return serve(args);
  RunnerOptions options;
  try {
    options.controller.sample_period = static_cast<double>(period_ns_of(args.rate_hz)) * 1e-9;
  } catch (const std::invalid_argument& error) {
    throw UsageError(error.what());
  }
  options.controller.Kt = args.gains[0];
  options.controller.bt = args.gains[1];
  options.controller.max_stale_steps = args.max_stale_periods;
  options.controller.law =
      args.law == "collocated" ? phrod::EmbeddedLaw::kCollocated : phrod::EmbeddedLaw::kIdaPbc;
  options.duration = args.duration;
  for (int a = 0; a < 2; ++a) {
    if (!std::isfinite(args.setpoint_um[a])) {
      char text[32];
      std::snprintf(text, sizeof(text), "%g", args.setpoint_um[a]);
      throw UsageError(std::string("--setpoint-um ") + (a ? "y" : "x") + " = " + text +
                       " µm is invalid: it must be finite");
    }
    options.setpoint[a] = args.setpoint_um[a] * 1e-6;
  }
  if (args.law == "observer") {
    ObserverLawOptions observer;
    observer.elements = args.observer_elements;
    observer.modal_gain = args.modal_gain;
    try {
      configure_observer_law(options.controller, observer);
    } catch (const std::invalid_argument& error) {
      throw UsageError(error.what());
    }
  }
  try {
    options.validate();
  } catch (const std::invalid_argument& error) {
    // The controller's own sentence, with the flag that set the field in front.
    std::string text = error.what();
    if (text.rfind("EmbeddedControllerConfig.Kt", 0) == 0 ||
        text.rfind("EmbeddedControllerConfig.bt", 0) == 0) {
      text = "--gains: " + text;
    } else if (text.find("velocity_cutoff_hz") != std::string::npos) {
      char rate[32];
      std::snprintf(rate, sizeof(rate), "%g", args.rate_hz);
      text = std::string("--rate-hz = ") + rate +
             " Hz is invalid for the controller (its tube-velocity filter needs a rate above "
             "twice its cutoff): " +
             text;
    }
    throw UsageError(text);
  }

  std::unique_ptr<RealtimeIo> io;
  ShmPlantIo* shm = nullptr;
  try {
    if (args.plant == "simulated") {
      SimulatedPlantOptions plant;
      plant.elements = args.elements;
      io = std::make_unique<SimulatedPlantIo>(plant, options.controller.sample_period);
    } else if (args.plant == "iio") {
#ifdef PHROD_HAVE_IIO
      io = std::make_unique<IioPlantIo>(read_iio_config(args.iio_config), options.controller);
#else
      throw UsageError(
          "--plant = 'iio' is invalid: this phrod-rt was built without libiio (install "
          "libiio-dev and configure again: PHROD_WITH_IIO)");
#endif
    } else {
      auto link = std::make_unique<ShmPlantIo>(args.shm_name, options.controller.sample_period,
                                               options.controller.amplifier_gain,
                                               args.peer_timeout_periods);
      shm = link.get();
      io = std::move(link);
    }
  } catch (const std::invalid_argument& error) {
    throw UsageError(error.what());
  }
  // The log's writer thread first: threads made after SCHED_FIFO would inherit it.
  std::unique_ptr<PeriodLog> log;
  if (!args.log_path.empty()) {
    log = std::make_unique<PeriodLog>(args.log_path, options.controller.sample_period);
  }

  install_signal_handlers();
  const RealtimeState realtime = enter_realtime_or_warn(args);

  RunnerResult result;
  result.planned = static_cast<std::int64_t>(
      std::floor(options.duration / options.controller.sample_period + 1e-9));
  std::string fault;
  if (shm && !shm->wait_for_peer(args.peer_wait, &g_stop)) {
    fault = shm->fault();
    for (int a = 0; a < 2; ++a) io->output(a).write(0.0);
    io->end_tick(-1);
    for (int a = 0; a < 2; ++a) result.delivered_after_stop[a] = io->delivered_voltage(a);
  } else if (!g_stop) {
    MonotonicClock clock;
    result = run_realtime(*io, options, clock, log.get(), &g_stop);
    fault = result.fault;
  }
  if (shm) shm->finish(!fault.empty());
  std::string log_error;
  if (log) log_error = log->finish(true);
  if (!log_error.empty() && fault.empty()) fault = "the log failed: " + log_error;
  const int stopped_by = g_stop;
  const std::uint32_t latched = (result.status_union[0] | result.status_union[1]) &
                                static_cast<std::uint32_t>(phrod::kFaultLatched);
  if (fault.empty() && latched) {
    fault = "a controller fault latched (status bits x " + std::to_string(result.status_union[0]) +
            ", y " + std::to_string(result.status_union[1]) + "): the output was held at 0 V";
  }

  const auto us = [](double ns) { return json_number(ns * 1e-3); };
  const LatencyHistogram& latency = result.latency;
  const LatencyHistogram& work = result.work;
  if (args.json) {
    std::string warnings = "[";
    std::size_t start = 0;
    while (start < realtime.warning.size()) {
      const std::size_t end = realtime.warning.find('\n', start);
      if (warnings.size() > 1) warnings += ", ";
      warnings += json_string(realtime.warning.substr(start, end - start));
      start = end + 1;
    }
    warnings += "]";
    std::printf(
        "{\"plant\": %s, \"law\": %s, \"gains\": [%s, %s], \"modal_gain_per_s\": %s, "
        "\"rate_hz\": %s, \"duration_s\": %s, \"ticks\": %lld, "
        "\"planned_ticks\": %lld, \"latency_p50_us\": %s, \"latency_p99_us\": %s, "
        "\"latency_p999_us\": %s, \"latency_max_us\": %s, \"latency_min_us\": %s, "
        "\"latency_mean_us\": %s, \"jitter_us\": %s, \"work_p50_us\": %s, \"work_p99_us\": %s, "
        "\"work_max_us\": %s, \"overruns\": %lld, \"setpoint_um\": [%s, %s], "
        "\"final_tip_um\": [%s, %s], \"final_error_um\": %s, \"status_x\": %u, "
        "\"status_y\": %u, \"fault\": %s, \"stopped_by\": %s, \"output_after_stop_V\": [%s, "
        "%s], \"memory_locked\": %s, \"sched_fifo\": %s, \"priority\": %d, \"warnings\": %s, "
        "\"log\": %s, \"log_records\": %lld, \"histogram_bin_us\": %s}\n",
        json_string(args.plant).c_str(), json_string(args.law).c_str(),
        json_number(args.gains[0]).c_str(), json_number(args.gains[1]).c_str(),
        args.law == "observer" ? json_number(args.modal_gain).c_str() : "null",
        json_number(args.rate_hz).c_str(), json_number(args.duration).c_str(),
        static_cast<long long>(result.ticks), static_cast<long long>(result.planned),
        us(latency.quantile_ns(0.5)).c_str(), us(latency.quantile_ns(0.99)).c_str(),
        us(latency.quantile_ns(0.999)).c_str(), us(static_cast<double>(latency.max_ns())).c_str(),
        us(static_cast<double>(latency.min_ns())).c_str(), us(latency.mean_ns()).c_str(),
        us(latency.stddev_ns()).c_str(), us(work.quantile_ns(0.5)).c_str(),
        us(work.quantile_ns(0.99)).c_str(), us(static_cast<double>(work.max_ns())).c_str(),
        static_cast<long long>(result.overruns), json_number(args.setpoint_um[0]).c_str(),
        json_number(args.setpoint_um[1]).c_str(), json_number(result.final_tip[0] * 1e6).c_str(),
        json_number(result.final_tip[1] * 1e6).c_str(),
        json_number(result.final_error * 1e6).c_str(), result.status_union[0],
        result.status_union[1], fault.empty() ? "null" : json_string(fault).c_str(),
        stopped_by ? json_string(signal_name(stopped_by)).c_str() : "null",
        json_number(result.delivered_after_stop[0]).c_str(),
        json_number(result.delivered_after_stop[1]).c_str(),
        realtime.memory_locked ? "true" : "false", realtime.fifo ? "true" : "false",
        realtime.priority, warnings.c_str(),
        args.log_path.empty() || !log_error.empty() ? "null" : json_string(args.log_path).c_str(),
        log ? log->records_written() : 0LL, us(static_cast<double>(latency.bin_ns())).c_str());
  } else {
    std::printf(
        "phrod-rt: %lld of %lld periods at %g Hz (%s plant); wake-up latency p50 %.1f µs, p99 "
        "%.1f µs, p99.9 %.1f µs, max %.1f µs; %lld overruns; final error %.4g µm\n",
        static_cast<long long>(result.ticks), static_cast<long long>(result.planned), args.rate_hz,
        args.plant.c_str(), latency.quantile_ns(0.5) * 1e-3, latency.quantile_ns(0.99) * 1e-3,
        latency.quantile_ns(0.999) * 1e-3, static_cast<double>(latency.max_ns()) * 1e-3,
        static_cast<long long>(result.overruns), result.final_error * 1e6);
  }
  std::fflush(stdout);
  if (stopped_by) {
    std::fprintf(stderr, "phrod-rt: stopped by %s: the actuator at 0 V%s\n",
                 signal_name(stopped_by), log && log_error.empty() ? ", the log complete" : "");
    return 130;
  }
  if (!fault.empty()) {
    std::fprintf(stderr, "phrod-rt: fault: %s; the actuator was driven to 0 V\n", fault.c_str());
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const UsageError& error) {
    std::fprintf(stderr, "%sphrod-rt: error: %s\n", kUsage, error.what());
    return 2;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "phrod-rt: error: %s\n", error.what());
    return 1;
  }
}
