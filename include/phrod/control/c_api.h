/* phrod C API: the embedded IDA-PBC controller (thesis eq. 61) for C programs, S-functions and
 * firmware. One axis per controller. Opaque handles, int status codes, no exceptions across the
 * boundary; phrod_controller_step allocates nothing and takes no lock.
 *
 * Storage is the caller's: phrod_controller_init places a controller in a buffer of
 * phrod_controller_size() bytes aligned to phrod_controller_alignment() (static memory on a
 * target without a heap). phrod_controller_create/destroy are conveniences that use malloc,
 * outside the control loop. Units: SI (m, s, V, N).
 *
 * Everything here is in the library phrod_embedded (Eigen only, no SUNDIALS). The observer law's
 * reduced model is derived on the host by phrod_controller_derive_fiber_model, declared in
 * phrod/loop/c_api_host.h and linked from phrod_core. */
#ifndef PHROD_C_API_H
#define PHROD_C_API_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct phrod_controller phrod_controller;

/* Return codes of every function that returns int. */
enum {
  PHROD_OK = 0,
  PHROD_ERROR_NULL_POINTER = -1,
  PHROD_ERROR_INVALID_CONFIG = -2,
  PHROD_ERROR_BUFFER_TOO_SMALL = -3,
  PHROD_ERROR_INVALID_VALUE = -4,
  PHROD_ERROR_OUT_OF_MEMORY = -5
};

/* Status bits of phrod_output.status. */
#define PHROD_STATUS_SATURATED 0x1u
#define PHROD_FAULT_NONFINITE_SAMPLE 0x2u
#define PHROD_FAULT_SAMPLE_OUT_OF_RANGE 0x4u
#define PHROD_FAULT_STALE_SAMPLE 0x8u
#define PHROD_FAULT_LATCHED 0x10u
#define PHROD_FAULT_FROZEN_SAMPLE 0x20u /* a sensor's value stopped changing (max_frozen_steps) */
#define PHROD_FAULT_ACTUATOR 0x40u      /* set by a C++ loop around (amplifier overload) */
#define PHROD_FAULT_LOG_WRITE 0x80u     /* set by a C++ loop around (the sample log failed) */
#define PHROD_FAULT_NONFINITE_FORCE 0x100u /* the law overflowed (absurd gains and setpoint) */
/* Every PHROD_FAULT_* bit: status & PHROD_FAULT_MASK is nonzero when any fault is raised. */
#define PHROD_FAULT_MASK 0x1FEu

typedef struct {
  double sample_period;      /* s */
  double stiffness;          /* tube K, N/m */
  double damping;            /* tube b, N s/m */
  double force_factor;       /* V/N */
  double kt;                 /* N/m */
  double bt;                 /* N s/m */
  double velocity_cutoff_hz; /* q_pzt filtered-derivative cut-off, Hz */
  double voltage_min;        /* tube voltage limits, V */
  double voltage_max;
  double amplifier_gain; /* tube voltage / DAC command */
  double sensor_min;     /* valid sensor range, m */
  double sensor_max;
  int max_stale_steps;           /* steps without a new sample before a stale fault */
  double bumpless_time_constant; /* s */
  double safe_voltage;           /* output while a fault is latched, V */
  int law;                       /* PHROD_LAW_IDA_PBC, PHROD_LAW_COLLOCATED or PHROD_LAW_OBSERVER */
  /* Observer law only (active damping of the fibre's first bending mode): */
  double modal_gain;         /* g, 1/s: the damping asks the tube for q_d = g delta^ */
  double model_a[16];        /* reduced model z' = A z + B F, z = [p_pzt, q_pzt, delta, delta'], */
  double model_b[4];         /*   A row-major; derive on the host (phrod/loop/c_api_host.h) */
  double force_noise;        /* observer process noise on the tube force, N/sqrt(Hz) */
  double mode_noise;         /* on the mode's acceleration, m/s^2/sqrt(Hz) */
  double sensor_noise;       /* per-sample sensor std, m */
  int latency_periods;       /* sensor latency the observer compensates, 0..15 (every law) */
  double bumpless_threshold; /* setpoint jumps above this (m) are bumpless; smaller act at once */
  int max_frozen_steps; /* fresh samples of exactly equal value before a frozen fault; 0: off */
} phrod_controller_config;

/* Control laws (phrod_controller_config.law). */
enum { PHROD_LAW_IDA_PBC = 0, PHROD_LAW_COLLOCATED = 1, PHROD_LAW_OBSERVER = 2 };

typedef struct {
  double position;   /* m */
  uint32_t sequence; /* advances with each new conversion */
} phrod_sample;

typedef struct {
  double voltage;           /* tube voltage after clamping, V */
  double command;           /* amplifier input, V */
  double force;             /* beta before clamping, N */
  double actuator_velocity; /* q_pzt estimate, m/s */
  uint32_t status;          /* PHROD_STATUS_* and PHROD_FAULT_* bits */
} phrod_output;

/* The tube's nonlinearity a controller compensates (phrod/control/tube_nonlinearity.hpp): a
 * Prandtl-Ishlinskii hysteresis (play thresholds in V, the first 0, increasing; weights, the
 * first > 0 and every partial sum > 0), creep terms (weights, time constants in s) and a gain.
 * phrod_tube_model_identity fills the identity (the linear tube: no compensation). */
typedef struct {
  int play_count;        /* 1..16 */
  double thresholds[16]; /* V */
  double weights[16];
  int creep_term_count; /* 0..8 */
  double creep_weights[8];
  double creep_time_constants[8]; /* s */
  double gain;                    /* > 0 */
} phrod_tube_model;

/* Fills the defaults: Table 7 tube, the rig gains of §6.3 (kt 500, bt 1), 10 kHz, eq. (61). */
void phrod_controller_default_config(phrod_controller_config* config);
size_t phrod_controller_size(void);
size_t phrod_controller_alignment(void);
int phrod_controller_init(void* buffer, size_t size, const phrod_controller_config* config,
                          phrod_controller** controller);
int phrod_controller_create(const phrod_controller_config* config, phrod_controller** controller);
/* Frees a controller made by phrod_controller_create; does nothing for one made by _init. */
void phrod_controller_destroy(phrod_controller* controller);
int phrod_controller_step(phrod_controller* controller, phrod_sample tip, phrod_sample actuator,
                          phrod_output* output);
int phrod_controller_set_gains(phrod_controller* controller, double kt, double bt);
int phrod_controller_set_target(phrod_controller* controller, double target);
int phrod_controller_reset(phrod_controller* controller);
void phrod_tube_model_identity(phrod_tube_model* model);
/* Compensates `model` from the next step on: the controller sends the model's exact inverse of
 * the voltage its law asks for, and steps the model with the voltage sent. The model starts at
 * rest (0 V): call this before the first step or with the tube at rest. Validates (a sentence
 * in phrod_last_error on PHROD_ERROR_INVALID_VALUE, the controller unchanged); configuration
 * time, not the loop (it may allocate while validating). */
int phrod_controller_set_compensation(phrod_controller* controller, const phrod_tube_model* model);
/* Two coupled axes as one controller (phrod/control/two_axis_controller.hpp): the x and y
 * controllers' laws ask for effective voltages in the sensors' axes, the decoupling (the exact
 * inverse of the tube's x-y coupling, phrod/control/axis_coupling.hpp) turns them into the
 * electrode inputs, each axis's compensation (phrod_xy_controller_set_compensation) into
 * voltages. A fault on one axis puts both safe. Storage: phrod_xy_controller_size() bytes
 * aligned to phrod_xy_controller_alignment(); step allocates nothing. Samples and outputs are
 * arrays of two, [0] x and [1] y. */
typedef struct phrod_xy_controller phrod_xy_controller;
typedef struct {
  double axis_gains[2];   /* g_x, g_y in [1e-3, 1e3] */
  double coupling[4];     /* C row-major, max|C_ij| in [1e-3, 1e3], invertible
                           (|det| >= 1e-6 max|C_ij|^2) */
  double sensor_rotation; /* theta, rad, in [-pi, pi] */
} phrod_axis_coupling;
void phrod_axis_coupling_identity(phrod_axis_coupling* coupling);
size_t phrod_xy_controller_size(void);
size_t phrod_xy_controller_alignment(void);
int phrod_xy_controller_init(void* buffer, size_t size, const phrod_controller_config* x,
                             const phrod_controller_config* y, phrod_xy_controller** controller);
int phrod_xy_controller_step(phrod_xy_controller* controller, const phrod_sample tip[2],
                             const phrod_sample actuator[2], phrod_output output[2]);
int phrod_xy_controller_set_target(phrod_xy_controller* controller, double x, double y);
int phrod_xy_controller_reset(phrod_xy_controller* controller);
int phrod_xy_controller_set_compensation(phrod_xy_controller* controller, int axis,
                                         const phrod_tube_model* model);
/* Decouples with `coupling` from the next step on (identity: none). Validates (a sentence
 * naming the field, its value and range in phrod_last_error on PHROD_ERROR_INVALID_VALUE, the
 * controller unchanged); configuration time. */
int phrod_controller_set_axis_coupling(phrod_xy_controller* controller,
                                       const phrod_axis_coupling* coupling);
/* Iterative learning control over repeated frames (phrod/control/learning_buffer.hpp): one
 * axis's learned reference over a frame and the measured error of the frame being run, with the
 * update r <- Q (r + L e) between frames, L a non-causal FIR (the frame mirrored at its ends)
 * and Q an IIR run forward and backward as scipy.signal.filtfilt(padtype="even"), both computed
 * on the host (phrod.scenarios.learning.IlcDesign.learning_taps, q_coefficients). Double
 * buffered: phrod_learning_update may run in a lower-priority context while the next frame
 * runs; phrod_learning_begin_frame swaps a finished update in. reference/record are O(1) and
 * allocate nothing; the update allocates nothing. Storage: phrod_learning_size() bytes
 * (about 1.6 MB: frames up to PHROD_LEARNING_MAX_SAMPLES samples). */
typedef struct phrod_learning phrod_learning;

#define PHROD_LEARNING_MAX_SAMPLES 20000

typedef struct {
  int samples;                 /* the frame's samples N, 2..PHROD_LEARNING_MAX_SAMPLES */
  const double* learning_taps; /* L: (L e)[n] = sum_j taps[j] e[n + advance - j] */
  int learning_tap_count;      /* 1..2N-2 (2N-2: L exactly, on the mirrored frame) */
  int learning_advance;        /* 0..count-1 */
  const double* q_numerator;   /* Q's b, q_length values */
  const double* q_denominator; /* Q's a: a[0] != 0, every root inside the unit circle */
  int q_length;                /* 0: no Q; else 1..9, and N > 3 q_length */
  int window_first;            /* the samples the frame's error is judged on; */
  int window_count;            /*   count 0: the whole frame */
} phrod_learning_config;

typedef struct {
  double max_abs_error; /* over the window, the error's unit (m) */
  double rms_error;
  int samples;
} phrod_frame_error;

size_t phrod_learning_size(void);
size_t phrod_learning_alignment(void);
/* Validates `config` (a sentence naming the bad argument in phrod_last_error) and places the
 * buffer in `buffer`; the reference starts at 0 (load one with phrod_learning_load_reference). */
int phrod_learning_init(void* buffer, size_t size, const phrod_learning_config* config,
                        phrod_learning** learning);
int phrod_learning_create(const phrod_learning_config* config, phrod_learning** learning);
void phrod_learning_destroy(phrod_learning* learning);
/* The active reference, `count` (= N) finite values; drops a pending update and the records. */
int phrod_learning_load_reference(phrod_learning* learning, const double* reference, int count);
/* Starts a frame; *swapped (may be NULL) is 1 when a finished update became the reference. */
int phrod_learning_begin_frame(phrod_learning* learning, int* swapped);
/* Per control period: the learned reference at sample k, and the measured error e_k (in order,
 * 0..N-1, finite). */
int phrod_learning_reference(const phrod_learning* learning, int k, double* reference);
int phrod_learning_record(phrod_learning* learning, int k, double error);
/* Closes the frame's record (all N samples) and gives its max and RMS error over the window. */
int phrod_learning_end_frame(phrod_learning* learning, phrod_frame_error* error);
/* pending <- Q (active + L closed error); taken by the next begin_frame. */
int phrod_learning_update(phrod_learning* learning);
/* Copies the active reference (count = N values) out. */
int phrod_learning_copy_reference(const phrod_learning* learning, double* reference, int count);

/* On-line estimation of the first bending mode and the tube's static gain
 * (phrod/control/mode_estimator.hpp): recursive least squares with forgetting on an ARX model of
 * the decimated tube -> tip - tube signals and on the tube's equation in filtered signals
 * (voltage -> tube, bias-compensated for the sensors' noise), from what the loop has, with an
 * excitation monitor that holds the estimate when the data does not excite, a bounded
 * covariance and standard errors. Per axis, one estimator beside each controller. step is O(1)
 * between updates and bounded on the update periods, allocates nothing, never returns NaN (a
 * held estimate and a status bit instead). Storage: phrod_estimator_size() bytes. */
typedef struct phrod_estimator phrod_estimator;

/* Status bits of phrod_estimate.status (the last update's, or the estimate's origin). */
#define PHROD_ESTIMATOR_MODE_NOT_EXCITED 0x1u
#define PHROD_ESTIMATOR_TUBE_NOT_EXCITED 0x2u
#define PHROD_ESTIMATOR_MODE_NOT_RESONANT 0x4u
#define PHROD_ESTIMATOR_TUBE_UNSTABLE 0x8u
#define PHROD_ESTIMATOR_SAMPLE_SKIPPED 0x10u
#define PHROD_ESTIMATOR_REJECTED 0x20u
#define PHROD_ESTIMATOR_COVARIANCE_BOUNDED 0x40u
#define PHROD_ESTIMATOR_MODE_FROM_PRIOR 0x80u
#define PHROD_ESTIMATOR_GAIN_FROM_PRIOR 0x100u
#define PHROD_ESTIMATOR_OUT_OF_BAND 0x200u /* the data lie mostly above the models' band: held */

typedef struct {
  double sample_period;            /* the control period, s */
  int decimation;                  /* control periods per update of the mode model, 1..1000 */
  int tube_decimation;             /* control periods per update of the tube model, 1..1000 */
  int latency_periods;             /* the sensors' latency, 0..15 */
  double forgetting_factor;        /* per update, (0.5, 1] */
  double initial_covariance;       /* P0 = p0 I (normalised units), > 0 */
  double covariance_limit;         /* max trace(P), >= 5 p0 */
  double excitation_threshold;     /* hold below this smallest regressor eigenvalue, >= 0 */
  double sensor_noise;             /* each position sensor's noise std per sample, m, >= 0 */
  double position_scale;           /* m, > 0: positions normalised by it */
  double voltage_scale;            /* V, > 0 */
  double first_mode_hz;            /* the prior (the controller's model), Hz */
  double first_mode_damping_ratio; /* (0, 1) */
  double static_gain;              /* tube position per volt, m/V */
  double tube_frequency_hz;        /* the tube's pole pair, Hz */
  double tube_damping_ratio;       /* > 0, != 1 */
  double tube_filter_hz;           /* the tube model's state-variable filter, (0, 0.05 / T] Hz */
  double out_of_band_limit;        /* hold both models above this out-of-band share, (0, 1] */
} phrod_estimator_config;

typedef struct {
  double first_mode_hz;
  double first_mode_hz_standard_error;
  double first_mode_damping_ratio;
  double first_mode_damping_ratio_standard_error;
  double static_gain; /* m/V */
  double static_gain_standard_error;
  double tube_frequency_hz;
  double tube_damping_ratio;
  double mode_excitation; /* the smallest regressor eigenvalue of each model */
  double tube_excitation;
  long mode_updates; /* updates taken (excited, finite) */
  long tube_updates;
  long steps;
  uint32_t status;          /* PHROD_ESTIMATOR_* bits */
  double out_of_band_share; /* the deflection's power within the blocks over its total */
} phrod_estimate;

/* Fills the defaults: 10 kHz, decimation 50, latency 1, lambda 0.995, 20 nm noise, the thesis
 * fibre's prior. */
void phrod_estimator_default_config(phrod_estimator_config* config);
size_t phrod_estimator_size(void);
size_t phrod_estimator_alignment(void);
/* Validates `config` (PHROD_ERROR_INVALID_CONFIG and a sentence naming the field in
 * phrod_last_error) and places the estimator in `buffer`, at its prior. */
int phrod_estimator_init(void* buffer, size_t size, const phrod_estimator_config* config,
                         phrod_estimator** estimator);
int phrod_estimator_create(const phrod_estimator_config* config, phrod_estimator** estimator);
void phrod_estimator_destroy(phrod_estimator* estimator);
/* Per control period, after phrod_controller_step: the voltage it sent (phrod_output.voltage)
 * and the tube and tip samples it used. *status (may be NULL): this step's bits. */
int phrod_estimator_step(phrod_estimator* estimator, double voltage, double tube, double tip,
                         uint32_t* status);
int phrod_estimator_read(const phrod_estimator* estimator, phrod_estimate* estimate);
int phrod_estimator_reset(phrod_estimator* estimator);
/* The model update: writes into `config` (an observer-law controller configuration) its reduced
 * model with the first mode moved to the estimate and the tube's K = 1 / (force_factor g) in the
 * model and in config->stiffness; a part still at its prior is left as it is. Bounded time, no
 * heap: run it in a lower-priority task and start a controller on the new configuration there
 * (phrod_controller_init in a second buffer), swapped in between frames. PHROD_ERROR_INVALID_VALUE
 * when config's model is not a valid reduced model or the refresh fails (config unchanged). */
int phrod_estimator_refresh_config(const phrod_estimator* estimator,
                                   phrod_controller_config* config);

/* The sentence describing the last failed call on this thread ("" if none). */
const char* phrod_last_error(void);

#ifdef __cplusplus
}
#endif

#endif /* PHROD_C_API_H */
