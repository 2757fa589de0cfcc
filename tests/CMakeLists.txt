## deal.II-style test suite: every NAME.cc (linked to the library) and every
## NAME.prm (run through step-pfem) is compared against NAME.output by numdiff.
set(TEST_LIBRARIES pfem)
set(TEST_TARGET step-pfem)
include_directories(${CMAKE_SOURCE_DIR}/include ${CMAKE_SOURCE_DIR}/tests)
add_definitions(-DPFEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
deal_ii_pickup_tests()

# The real executable on bad input: one line on stderr naming the problem and
# a non-zero exit code (the messages themselves are checked by bad_input.cc).
function(pfem_expect_failure name pattern)
  add_test(NAME ${name}
    COMMAND sh -c "! \"$0\" \"$@\" 2>${name}.stderr && grep -qF -e \"${pattern}\" ${name}.stderr && test $(wc -l < ${name}.stderr) -eq 1"
            $<TARGET_FILE:step-pfem> ${ARGN}
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endfunction()
pfem_expect_failure(step_pfem_missing_file "cannot open parameter file"
  ${CMAKE_CURRENT_SOURCE_DIR}/data/does_not_exist.prm)
pfem_expect_failure(step_pfem_zero_alpha "Remeshing/Alpha = 0"
  ${CMAKE_CURRENT_SOURCE_DIR}/data/zero_alpha.prm)
pfem_expect_failure(step_pfem_no_arguments "usage: step-pfem")
pfem_expect_failure(step_pfem_failure_stops
  "numerical failure: step 1 at t = 0 s, dt = 0.04 s: an element would invert; stopping"
  ${CMAKE_CURRENT_SOURCE_DIR}/data/step_cut_stop.prm)
# A door far too fast for the spacing: its stable step C h / |v| is below the
# minimum, so the run stops before the first step instead of solving it.
pfem_expect_failure(step_pfem_stable_step_below_minimum
  "step 1 at t = 0 s: the stable time step C h / |v|max = 2e-09 s (|v|max = 1e+06 m/s) is below Time stepping/Minimum time step = 1e-07 s; stopping"
  ${CMAKE_CURRENT_SOURCE_DIR}/column_collapse_coarse.prm --set "Scene/Door speed=1e6"
  --set Output/Directory=stable_step_below_minimum --overwrite)
# The triangular grid needs room between the block and the right wall:
# refused in a tank the block fills.
pfem_expect_failure(step_pfem_hexagonal_block_fills_tank
  "Scene/Tank width = 0.1 is not allowed: must exceed Scene/Block width + 1.5 Remeshing/Particle spacing with Scene/Particle arrangement = hexagonal"
  ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm --set "Scene/Particle arrangement=hexagonal")
add_test(NAME step_pfem_help COMMAND step-pfem --help)
set_tests_properties(step_pfem_help PROPERTIES PASS_REGULAR_EXPRESSION "usage: step-pfem scene.prm")

# doc/parameters.md is what the program declares (regenerate it with
# contrib/make_parameter_reference.sh when this fails).
add_test(NAME parameter_reference_in_sync
  COMMAND sh -c "${CMAKE_SOURCE_DIR}/contrib/make_parameter_reference.sh ${CMAKE_BINARY_DIR} parameters.md > /dev/null && diff -q ${CMAKE_SOURCE_DIR}/doc/parameters.md parameters.md"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# --set overrides entries of the file: the end time set to 3 steps of 1 ms,
# and the bound that checks it (exit code 4 if the override had no effect).
add_test(NAME step_pfem_set_override
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm
          --set "Time stepping/End time=0.003" --set "Output/Directory=set_override"
          --set "Output/Print interval=0" --set "Checks/Bounds=steps >= 3; steps <= 3"
          --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# The volume correction shared out uniformly: the bounds of the .prm test
# (area within 0.5%, deposit within 15% of the measurement) must hold too
# (exit code 4 if one does not).
add_test(NAME step_pfem_volume_correction_uniform
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/column_collapse_volume_correction.prm
          --set "Remeshing/Volume correction weighting=uniform"
          --set "Output/Directory=volume_correction_uniform" --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# A column at rest from the start (the door kept closed) never flowed, so
# it keeps dt_max with `Maximum time step at rest` on: the same 691 steps
# as tests/column_at_rest.prm, within the same creep bound.
add_test(NAME step_pfem_rest_step_never_flowed
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/column_at_rest.prm
          --set "Time stepping/Maximum time step at rest=5e-3"
          --set "Checks/Bounds=steps >= 691; steps <= 691; max_displacement_m <= 2.5e-5"
          --set "Output/Directory=rest_step_never_flowed" --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# The factor in single precision, refined in double to the backward error
# 1e-12: the coarse collapse of tests/column_collapse_coarse.prm must end
# where the double factor's does (that test's output: 4 444 iterations, l_inf
# 0.18674423 m, h_inf 0.074973063 m) to 7 digits, with no solve redone in
# double.
add_test(NAME step_pfem_single_precision_factor
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/column_collapse_coarse.prm
          --set "Flow solver/Direct solver package=Supernodal_LDLT_single"
          --set "Checks/Bounds=nonlinear_iterations >= 4444; nonlinear_iterations <= 4444; l_inf_m >= 0.1867441; l_inf_m <= 0.1867443; h_inf_m >= 0.07497305; h_inf_m <= 0.07497307"
          --set "Output/Directory=single_precision_factor" --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(step_pfem_single_precision_factor PROPERTIES
  FAIL_REGULAR_EXPRESSION "a solve of Supernodal_LDLT_single did not refine")
# Taylor-Hood water is too badly conditioned for a float factor: on 42 of
# the meshes of tests/dam_break_taylor_hood.prm a solve does not refine to
# the backward error, and it and the mesh's later solves use the double
# factor, which must give that test's output (front 0.080283504 m, max
# velocity 0.85875057 m/s) to 8 digits. The short vector kernels, so that
# the count is the same on every x86-64 processor (41 with the wide ones
# of an AVX2 processor, 38 with Eigen's loops, with the same results).
add_test(NAME step_pfem_single_precision_fallback
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/dam_break_taylor_hood.prm
          --set "Flow solver/Direct solver package=Supernodal_LDLT_single"
          --set "Flow solver/Wide vector kernels=false"
          --set "Checks/Bounds=front_x_m >= 0.080283499; front_x_m <= 0.080283509; max_velocity_m_s >= 0.85875052; max_velocity_m_s <= 0.85875062"
          --set "Output/Directory=single_precision_fallback" --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(step_pfem_single_precision_fallback PROPERTIES
  PASS_REGULAR_EXPRESSION "note: on 42 meshes a solve of Supernodal_LDLT_single did not refine"
  FAIL_REGULAR_EXPRESSION "a check of Checks/Bounds failed")
# A preset file read after the scene sets the bounds (printed as "check ...")
# and an end time of 10 steps; --set comes last and cuts it to 3 steps.
add_test(NAME step_pfem_preset
  COMMAND step-pfem ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm
          ${CMAKE_CURRENT_SOURCE_DIR}/data/preset_short.prm
          --set "Time stepping/End time=0.003" --set "Output/Directory=preset"
          --set "Output/Print interval=0" --overwrite
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(step_pfem_preset PROPERTIES
  PASS_REGULAR_EXPRESSION "check steps <= 3: yes"
  FAIL_REGULAR_EXPRESSION "a check of Checks/Bounds failed")
pfem_expect_failure(step_pfem_set_bad_value
  "--set 'Remeshing/Alpha=abc': The string <abc> does not match"
  ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm --set Remeshing/Alpha=abc)
pfem_expect_failure(step_pfem_set_unknown_entry
  "--set 'Remeshing/Alpah=1.3'"
  ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm --set Remeshing/Alpah=1.3)

# The observed order of the time discretisation (tests/time_step_order.py):
# four step sizes on one mesh, two laws, the particles' final positions compared.
add_test(NAME step_pfem_time_step_order
  COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/time_step_order.py $<TARGET_FILE:step-pfem>
          ${CMAKE_CURRENT_SOURCE_DIR}/column_collapse_coarse.prm
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/time_step_order)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/time_step_order)
set_tests_properties(step_pfem_time_step_order PROPERTIES
  PASS_REGULAR_EXPRESSION "time step order: first, as expected")

# Refusal to mix two runs' results, bit-identical restart, progress on stderr
# (tests/run_control.sh): a scene and the parameter files read after it,
# stopped after stop_step steps and continued, in its own working directory.
function(pfem_run_control name stop_step)
  set(directory ${CMAKE_CURRENT_BINARY_DIR}/${name})
  file(MAKE_DIRECTORY ${directory})
  list(TRANSFORM ARGN PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  add_test(NAME step_pfem_${name}
    COMMAND env STOP_STEP=${stop_step}
            sh ${CMAKE_CURRENT_SOURCE_DIR}/run_control.sh $<TARGET_FILE:step-pfem> ${ARGN}
    WORKING_DIRECTORY ${directory})
endfunction()
pfem_run_control(run_control 20 dam_break_short.prm)
# Taylor-Hood, whose carried edge velocities are in the checkpoint.
pfem_run_control(run_control_taylor_hood 20 column_taylor_hood.prm)
# A mesh kept between remeshes (Remesh displacement > 0): the checkpoints
# fall on steps that did not remesh, and the continued run must rebuild the
# moved mesh from the positions at the last remesh.
pfem_run_control(run_control_kept_mesh 20 dam_break_short.prm data/remesh_displacement.prm)
# Remeshes at fixed times: the continued run must find the next one from
# the time it continues at (step 20 falls between two of them).
pfem_run_control(run_control_remesh_interval 20 dam_break_short.prm data/remesh_interval.prm)
# Remeshing/Free-surface alpha: the continued run must rebuild its mesh with
# the exposed particles of the mesh before it. Stopped at step 300 of 349 of
# the Koshizuka-Oka scene, while the water runs up the far wall: there the
# rule changes the mesh (a restart that forgot the exposed particles differs
# from step 301 on; at step 20 of the short dam break it would not).
pfem_run_control(run_control_free_surface_alpha 300 dam_break_koshizuka_area.prm)

# A run whose particle insertion exceeds Remeshing/Maximum particles stops
# (the short dam break starts with 580 and inserts its 581st at step 34).
pfem_expect_failure(step_pfem_particle_limit
  "step 34 at t = 0.034 s: particle insertion gave 581 particles, more than Remeshing/Maximum particles = 580; stopping"
  ${CMAKE_CURRENT_SOURCE_DIR}/dam_break_short.prm --set "Remeshing/Maximum particles=580"
  --set Output/Directory=particle_limit --overwrite)

# A condition on a value the summary does not have is refused at the start.
pfem_expect_failure(step_pfem_unknown_check
  "Checks/Bounds: 'l_infinity_m' is not a summary value of this scene; allowed: steps,"
  ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm --set "Checks/Bounds=l_infinity_m >= 0"
  --set Output/Directory=unknown_check --overwrite)

# An output directory that cannot be created: one line naming the entry.
pfem_expect_failure(step_pfem_unwritable_output "Output/Directory: cannot create '/proc/pfem_test'"
  ${CMAKE_CURRENT_SOURCE_DIR}/hydrostatic_column.prm --set Output/Directory=/proc/pfem_test)

# The area check stops a run whose area drifts beyond Checks/Maximum area
# change (here set far below the change of any run: 0.17% after one step).
pfem_expect_failure(step_pfem_area_check "the area changed by"
  ${CMAKE_CURRENT_SOURCE_DIR}/dam_break_short.prm --set "Checks/Maximum area change=1e-6"
  --set Output/Directory=area_check --overwrite)
