"""Device names of `vinetrain bench` rows, from fake /proc trees."""

from __future__ import annotations

from pathlib import Path

from vinetrain.bench.device_info import cpu_name, device_name


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


ARM_CPUINFO = "".join(
    f"processor\t: {i}\nBogoMIPS\t: 48.00\nCPU implementer\t: 0x41\nCPU architecture: 8\nCPU part\t: 0xd0b\n\n"
    for i in range(4)
) + "Hardware\t: BCM2712\n"

X86_CPUINFO = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Core(TM) i7-8700 CPU @ 3.20GHz\n"


def test_board_model_from_device_tree(tmp_path):
    write(tmp_path / "proc/cpuinfo", ARM_CPUINFO)
    (tmp_path / "proc/device-tree").mkdir()
    (tmp_path / "proc/device-tree/model").write_bytes(b"NVIDIA Jetson Nano Developer Kit\x00")
    assert device_name(tmp_path) == "NVIDIA Jetson Nano Developer Kit"
    (tmp_path / "proc/device-tree/model").write_bytes(b"Raspberry Pi 4 Model B Rev 1.4\x00")
    assert device_name(tmp_path) == "Raspberry Pi 4 Model B Rev 1.4"
    assert device_name(tmp_path, gpu_name="NVIDIA H100 80GB HBM3") == "NVIDIA H100 80GB HBM3"


def test_cpu_model_x86_and_arm(tmp_path):
    write(tmp_path / "x86/proc/cpuinfo", X86_CPUINFO)
    assert device_name(tmp_path / "x86") == "Intel(R) Core(TM) i7-8700 CPU @ 3.20GHz"
    write(tmp_path / "arm/proc/cpuinfo", ARM_CPUINFO)
    assert device_name(tmp_path / "arm") == "BCM2712 (4x Cortex-A76)"


def test_cpu_model_big_little_and_foreign_parts(tmp_path):
    cores = [("0x41", "0xd05")] * 4 + [("0x41", "0xd0b")] * 2 + [("0x4e", "0x004")]  # Carmel is NVIDIA's
    text = "".join(f"CPU implementer\t: {impl}\nCPU part\t: {part}\n\n" for impl, part in cores)
    write(tmp_path / "proc/cpuinfo", "model name\t: ARMv8 Processor rev 0 (v8l)\n" + text)
    assert cpu_name(tmp_path) == "4x Cortex-A55 + 2x Cortex-A76 + 1x CPU part 0x004"
