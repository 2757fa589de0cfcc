#ifndef pfem_tests_h
#define pfem_tests_h

// Common set-up of the .cc tests, in the manner of deal.II's own test suite:
// deallog writes into the file "output", which numdiff compares with the
// checked-in NAME.output. Numbers are printed with a fixed precision so that
// the output does not depend on the last bits of floating point arithmetic.

#include <deal.II/base/logstream.h>
#include <deal.II/base/mpi.h>
#include <deal.II/base/parameter_handler.h>

#include <pfem/parameters.h>

#include <fstream>
#include <iomanip>

namespace PFEMTests
{
  struct LogToOutput
  {
    explicit LogToOutput(const unsigned int precision = 6)
      : file("output")
    {
      file << std::setprecision(precision);
      dealii::deallog.attach(file, /*print_job_id=*/false);
      dealii::deallog.depth_console(0);
    }

    ~LogToOutput()
    {
      dealii::deallog.detach();
    }

    std::ofstream file;
  };

  /// A yes/no line for a checked condition: a test fails if this flips.
  inline const char *
  check(const bool condition)
  {
    return condition ? "yes" : "NO";
  }

  /// The flow solver parameters as declared (the defaults of the .prm
  /// files), for tests that set only what they check. New entries get their
  /// default here instead of an uninitialised value.
  inline PFEM::Parameters::FlowSolver
  default_flow_solver_parameters()
  {
    dealii::ParameterHandler prm;
    PFEM::Parameters::declare(prm);
    PFEM::Parameters parameters;
    parameters.parse(prm);
    return parameters.solver;
  }
} // namespace PFEMTests

#endif
