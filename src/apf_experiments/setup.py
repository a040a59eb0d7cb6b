"""Install rules for the apf_experiments ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'apf_experiments'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='APF quadrotor maintainers',
    maintainer_email='maintainers@apf-quadrotor.invalid',
    description=(
        'The in-process closed loop, random worlds, benchmark figures and the experiments '
        'library over the APF planner, the controller and the simulator.'
    ),
    license='Apache-2.0',
)
