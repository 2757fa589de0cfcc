#ifndef pfem_block_amg_solver_h
#define pfem_block_amg_solver_h

#include <deal.II/lac/trilinos_precondition.h>
#include <deal.II/lac/vector.h>

#include <memory>
#include <vector>

class Epetra_CrsMatrix;

namespace PFEM
{
  using namespace dealii;

  /**
   * An iterative solver whose work per iteration grows like the number of
   * unknowns: FGMRES on the velocity-pressure system
   *
   *   [ A  G ] [u]   [f]
   *   [ D  P ] [p] = [g],
   *
   * right-preconditioned by the block upper triangular matrix [A G; 0 S]
   * with S = P - D diag(A)^-1 G, the approximate Schur complement that the
   * equilibration of the flow solver also uses. A^-1 and S^-1 are each
   * replaced by one V-cycle of algebraic multigrid (Trilinos ML). The
   * system is given as compressed rows, after the symmetric diagonal
   * scaling of FlowSolver::equilibrate_system().
   *
   * The multigrid hierarchies depend on the matrix values, so they are
   * built anew in every solve. The solve starts from the given x (the last
   * Picard iterate, a warm start).
   */
  class BlockAMGSolver
  {
  public:
    struct Settings
    {
      /// Stop when the residual is at most this times |b|...
      double relative_tolerance = 1e-10;
      /// ...or this times the residual of the initial guess.
      double reduction = 0.;
      unsigned int max_iterations = 1000;
    };

    BlockAMGSolver();
    ~BlockAMGSolver();

    /// The split into velocity and pressure unknowns (once per mesh); a
    /// node's velocity_components unknowns are numbered consecutively.
    void
    set_blocks(const std::vector<bool> &is_velocity_dof,
               const unsigned int       velocity_components);

    /**
     * Solve the n x n system given by row_start, column, value and rhs;
     * x holds the initial guess and receives the solution. Returns the
     * FGMRES iterations; throws SolverControl::NoConvergence.
     */
    unsigned int
    solve(const int           *row_start,
          const int           *column,
          const double        *value,
          const double        *rhs,
          double              *x,
          const Settings      &settings);

    /// Apply the preconditioner to r (used by FGMRES).
    void
    vmult(Vector<double> &z, const Vector<double> &r) const;

  private:
    /// A block in compressed rows and its copy as an Epetra matrix, with
    /// where each entry lies in the Epetra values.
    struct Block
    {
      std::vector<int>                  row_start{0};
      std::vector<int>                  column;
      std::vector<double>               value;
      std::unique_ptr<Epetra_CrsMatrix> matrix;
      std::vector<double *>             epetra_value;

      /// Create `matrix` with this pattern (once per mesh).
      void
      make_epetra_matrix();
      /// Copy `value` into `matrix`.
      void
      copy_values();
    };

    /// The patterns of A and -S, from that of the system (once per mesh).
    void
    make_block_patterns(const int *row_start, const int *column);

    /// The values of A and -S = -P + D diag(A)^-1 G from the system.
    void
    compute_block_values(const int *row_start, const int *column, const double *value);

    std::vector<int> velocity_dofs;  ///< system index of each velocity unknown
    std::vector<int> pressure_dofs;  ///< system index of each pressure unknown
    std::vector<int> block_index;    ///< index of each system unknown in its block
    std::vector<bool> is_velocity;
    /// ML settings of the velocity block: one constant mode per component.
    TrilinosWrappers::PreconditionAMG::AdditionalData velocity_amg_data;

    /// The system, for the product with G in vmult().
    const int    *system_row_start = nullptr;
    const int    *system_column    = nullptr;
    const double *system_value     = nullptr;

    bool  patterns_ready = false;
    Block velocity_block;
    Block negative_schur_complement;
    /// Position in velocity_block.value of each system entry of a velocity
    /// row and column (-1: none).
    std::vector<int> velocity_block_position;
    /// z_p = sign * (AMG of -S) r_p: -1, or +1 for a constrained pressure
    /// (a row with only its diagonal; found with the patterns).
    std::vector<double> pressure_sign;
    TrilinosWrappers::PreconditionAMG velocity_amg;
    TrilinosWrappers::PreconditionAMG schur_amg;

    /// Scratch of vmult().
    mutable Vector<double> velocity_residual, velocity_correction;
    mutable Vector<double> pressure_residual, pressure_correction;
  };
} // namespace PFEM

#endif
