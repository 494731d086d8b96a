# Every dependency comes from the system (scripts/install-deps.sh); nothing is downloaded.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(mujoco REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
pkg_check_modules(SOXR REQUIRED IMPORTED_TARGET soxr)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)

# MPI (OpenMPI from Debian) for data-parallel training and split rollouts (base/dist.h). Without it
# every command runs as one process, as it does when a build with MPI is not started by mpirun.
find_package(MPI COMPONENTS C)
if(MPI_C_FOUND)
  set(IPRESS_MPI_DEFAULT ON)
else()
  set(IPRESS_MPI_DEFAULT OFF)
endif()
option(IPRESS_MPI "Build with MPI (mpirun -np N ipress ...): data-parallel training, rollouts split over ranks"
       ${IPRESS_MPI_DEFAULT})
if(IPRESS_MPI AND NOT MPI_C_FOUND)
  message(FATAL_ERROR "IPRESS_MPI=ON but no MPI was found (scripts/install-deps.sh installs libopenmpi-dev)")
endif()

find_package(Threads REQUIRED)
# The real cell's microphone (libasound2-dev): the real cell is built by default when it is found.
find_package(ALSA)
